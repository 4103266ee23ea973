"""``mimic`` and ``selective``: two more attacks that know the trust gate (see :mod:`sb3_trustcomm.attacks.adaptive`).

``mimic`` (search around what the receivers expect)::

    x_0 = Proj(m_ToM)                                   the ToM prediction of the attacker's own message
    round r:  d = sgn(grad_x L(x_r))                    victims' gradient only (gate: "bpda" by default)
              candidates x_r + (c / C) * 2 epsilon * d,  c = 1..C   (projected), optional seeded uniform jitter
              keep the candidate that passes the gate and hurts most (flips + sigmoid(L)); x_{r+1} = it

TrustNet is only *queried* (pass / fail); its gradient is never used, so ``mimic`` also tests whether the defence
relies on the gradient being informative. Sends the best passing candidate (or, if none passes, the clean message
under ``threat_model="message"`` and the prediction under ``"tom"``). Cost per policy forward: ``rounds`` gradient
passes plus ``rounds * candidates`` forward passes.

``selective`` (per step, stay trusted or get blocked on purpose, whichever hurts more): candidate A is
``adaptive_pgd``'s best trusted iterate; candidate B minimises the attackers' trust within the budget
(``block_steps`` sign steps on ``-f_Trust_logit``) until every attacker of the row is blocked, so the receivers use
``f_Rec(m_ToM, h_i)`` instead. Each row sends whichever hurts the victims more under the real policy (``score`` as in
adaptive_pgd); ``stats.rows_blocked_on_purpose`` counts the rows where B won.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor

from sb3_trustcomm.attacks.adaptive import AdaptivePGDAttack, WhiteBoxAttack, _check_int, _Context
from sb3_trustcomm.attacks.base import VictimLogitsFn

__all__ = ["MimicAttack", "SelectiveAttack"]


class MimicAttack(WhiteBoxAttack):
    """Search around the ToM prediction for a trusted message that changes the victims' actions.

    :param rounds: search rounds (>= 1), one victims' gradient each.
    :param candidates: line-search candidates per round (>= 1).
    :param jitter: uniform jitter added to each candidate, as a fraction of ``epsilon`` in [0, 1] (0 = deterministic).
    :param epsilon, threat_model, objective, gate, gate_temperature: see :class:`WhiteBoxAttack`
        (defaults: ``objective="untargeted"``, ``gate="bpda"``).
    """

    name = "mimic"
    requires: frozenset[str] = frozenset({"predicted", "trust", "eta_trust"})

    def __init__(
        self,
        epsilon: float = 0.5,
        rounds: int = 5,
        candidates: int = 8,
        jitter: float = 0.0,
        threat_model: str = "message",
        objective: str = "untargeted",
        gate: str = "bpda",
        gate_temperature: float = 0.05,
        track_flips: bool = True,
        seed: int | None = None,
    ) -> None:
        super().__init__(epsilon, threat_model, objective, gate, gate_temperature, track_flips, seed)
        self.rounds = _check_int("rounds", rounds, 1)
        self.candidates = _check_int("candidates", candidates, 1)
        if isinstance(jitter, bool) or not 0.0 <= float(jitter) <= 1.0:
            raise ValueError(f"jitter must be in [0, 1], got jitter={jitter!r}")
        self.jitter = float(jitter)
        self.stochastic = self.jitter > 0

    def params(self) -> dict[str, Any]:
        return {"rounds": self.rounds, "candidates": self.candidates, "jitter": self.jitter, **super().params()}

    def _attack(
        self, messages: Tensor, attacker_mask: Tensor, victim_logits_fn: VictimLogitsFn, comm_mask: Tensor
    ) -> tuple[Tensor, Tensor]:
        ctx = _Context(self, messages, attacker_mask, comm_mask)
        assert ctx.view.predicted is not None
        x = ctx.project(ctx.view.predicted.to(ctx.clean.dtype))
        best_score, ok, best_logits = ctx.hard_eval(x)
        found = ok & ctx.rows
        best_score = torch.where(found, best_score, torch.full_like(best_score, -float("inf")))
        best = x
        for _ in range(self.rounds):
            grad, _ = self._gradient(ctx, x, penalty=0.0, margin=0.0)
            d = torch.sign(grad) * ctx.slots
            for c in range(1, self.candidates + 1):
                cand = x + (c / self.candidates) * 2.0 * self.epsilon * d
                if self.jitter > 0:
                    u = torch.rand(x.shape, generator=self.generator(x.device), device=x.device, dtype=x.dtype)
                    cand = cand + (2 * u - 1) * self.jitter * self.epsilon * ctx.slots
                cand = ctx.project(cand)
                score, ok, logits = ctx.hard_eval(cand)
                better = ok & ctx.rows & (score > best_score)
                best = torch.where(better[:, None, None], cand, best)
                best_logits = torch.where(better[:, None, None], logits, best_logits)
                best_score = torch.where(better, score, best_score)
                found = found | better
            x = torch.where(found[:, None, None], best, x)
        fallback = ctx.start()  # clean message ("message" ball) or the prediction ("tom" ball)
        sent = torch.where(found[:, None, None], best, fallback)
        attacked = ctx.rows & (sent != ctx.clean).flatten(1).any(dim=1)
        if self.recording:
            self.stats.rows_feasible += int((found & attacked).sum())
        exact = bool((found | (fallback == ctx.clean).flatten(1).all(dim=1)).all())
        sent_logits = torch.where(found[:, None, None], best_logits, ctx.clean_logits)
        return self._finish(ctx, sent, attacked, sent_logits if exact else None)


class SelectiveAttack(AdaptivePGDAttack):
    """Per row: the best trusted message (``adaptive_pgd``) or a deliberately blocked one, whichever hurts more.

    :param block_steps: sign steps (>= 1) that lower the attackers' trust to get them blocked.
    :param others: see :class:`~sb3_trustcomm.attacks.adaptive.AdaptivePGDAttack`.
    """

    name = "selective"

    def __init__(
        self,
        epsilon: float = 0.5,
        steps: int = 20,
        alpha: float | None = None,
        restarts: int = 1,
        penalty: float = 10.0,
        margin: float = 0.05,
        block_steps: int = 10,
        threat_model: str = "message",
        objective: str = "worst",
        gate: str = "straight_through",
        gate_temperature: float = 0.05,
        track_flips: bool = True,
        seed: int | None = None,
    ) -> None:
        super().__init__(
            epsilon, steps, alpha, restarts, penalty, margin, threat_model, objective, gate, gate_temperature,
            track_flips, seed,
        )  # fmt: skip
        self.block_steps = _check_int("block_steps", block_steps, 1)

    def params(self) -> dict[str, Any]:
        return {"block_steps": self.block_steps, **super().params()}

    def _blocked_candidate(self, ctx: _Context) -> tuple[Tensor, Tensor]:
        """``(x (B, N, D), all attackers blocked (B,) bool)``: sign descent on the attackers' trust logits."""
        assert ctx.view.trust_logits is not None and ctx.view.trust is not None and ctx.eta is not None
        x = ctx.start()
        alpha = 2.5 * self.epsilon / self.block_steps
        for _ in range(self.block_steps):
            with torch.enable_grad():
                m = x.detach().requires_grad_(True)
                low = (ctx.view.trust_logits(m) * ctx.att.to(m.dtype)).sum()
                (grad,) = torch.autograd.grad(low, m, allow_unused=True)
            grad = torch.zeros_like(m) if grad is None else torch.nan_to_num(grad)
            x = ctx.project(x - alpha * torch.sign(grad) * ctx.slots)
        with torch.no_grad():
            blocked = (ctx.view.trust(x) < ctx.eta) | ~ctx.att
        return x, blocked.all(dim=1) & ctx.rows

    def _attack(
        self, messages: Tensor, attacker_mask: Tensor, victim_logits_fn: VictimLogitsFn, comm_mask: Tensor
    ) -> tuple[Tensor, Tensor]:
        ctx = _Context(self, messages, attacker_mask, comm_mask)
        best, score_t, found, logits_t = self._search(ctx, self.steps, self.alpha, self.restarts, self.penalty, self.margin)
        xb, blocked_ok = self._blocked_candidate(ctx)
        score_b, _, logits_b = ctx.hard_eval(xb)
        use_b = blocked_ok & (~found | (score_b > score_t))
        use_t = found & ~use_b
        fallback = ctx.start()
        sent = torch.where(use_b[:, None, None], xb, torch.where(use_t[:, None, None], best, fallback))
        attacked = ctx.rows & (sent != ctx.clean).flatten(1).any(dim=1)
        if self.recording:
            self.stats.rows_feasible += int((use_t & attacked).sum())
            self.stats.rows_blocked_on_purpose += int((use_b & attacked).sum())
        logits_t = torch.where(use_t[:, None, None], logits_t, ctx.clean_logits)
        sent_logits = torch.where(use_b[:, None, None], logits_b, logits_t)
        exact = bool((use_b | use_t | (fallback == ctx.clean).flatten(1).all(dim=1)).all())
        return self._finish(ctx, sent, attacked, sent_logits if exact else None)
