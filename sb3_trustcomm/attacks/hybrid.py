"""``hybrid``: the block-or-steer attack, per attacker and per step (white box: weights, ``eta_trust``, ToM prediction).

Why (issue 25): against a trust gate an attacker has two levers. It can *steer*, sending the in-budget message that
hurts the victims most while staying above ``eta_trust``, or it can get itself *blocked* on purpose, so that the
receivers fall back to ``f_Rec(m_ToM, h_i)``, which can hurt more than any trusted message when the fallback is
poor. ``selective`` (:mod:`sb3_trustcomm.attacks.mimic`) makes that choice for the whole row; ``hybrid`` searches
harder and chooses per attacker:

1. *steer* candidate: ``adaptive_pgd``'s constrained search (sign steps through the straight-through gate, best
   trusted iterate under the real policy) from ``restarts`` starts: the clean message, the projected ToM prediction
   and uniform points of the ball (seeded);
2. *block* candidate: sign descent on each attacker's trust logit, from the clean message and from the corner of the
   ball farthest from the ToM prediction; per attacker the start that ends with the lower trust is kept;
3. *choice*: the row starts from whichever of "all steer" and "all blocked" hurts more (as ``selective``), then each
   attacker in turn switches to its other candidate when that hurts the victims more under the real (hard-gate)
   policy (``score`` = victims whose greedy action changed + sigmoid of the objective). A steering attacker stays
   trusted, a blocking one stays blocked, since TrustNet scores each sender from its own message.

Every message stays in the ``epsilon`` ball of the threat model and in the message box. ``stats.rows_blocked_on_purpose``
counts rows in which at least one attacker is blocked on purpose, ``stats.rows_feasible`` the rows sent with every
attacker trusted. Cost per policy forward: ``restarts * (steps + 1)`` gradient passes, ``2 * block_steps`` trust
gradients and ``2 + n_attackers`` hard forwards. Deterministic for a seed; ``restarts <= 2`` uses no randomness.
"""

from __future__ import annotations

import torch
from torch import Tensor

from sb3_trustcomm.attacks.adaptive import _Context
from sb3_trustcomm.attacks.base import VictimLogitsFn
from sb3_trustcomm.attacks.mimic import SelectiveAttack

__all__ = ["HybridAttack"]


class HybridAttack(SelectiveAttack):
    """Per attacker and step: the best trusted message or a deliberately blocked one, whichever hurts the victims
    more (see the module docstring).

    :param steps: sign steps per restart of the steer search (>= 1).
    :param restarts: starts of the steer search (>= 1): clean, ToM prediction, then uniform points of the ball.
    :param block_steps: sign steps (>= 1) of each block search.
    :param others: see :class:`~sb3_trustcomm.attacks.adaptive.AdaptivePGDAttack`.
    """

    name = "hybrid"

    def __init__(
        self,
        epsilon: float = 0.5,
        steps: int = 40,
        alpha: float | None = None,
        restarts: int = 4,
        penalty: float = 10.0,
        margin: float = 0.05,
        block_steps: int = 20,
        threat_model: str = "message",
        objective: str = "untargeted",
        gate: str = "straight_through",
        gate_temperature: float = 0.05,
        track_flips: bool = True,
        seed: int | None = None,
    ) -> None:
        super().__init__(
            epsilon, steps, alpha, restarts, penalty, margin, block_steps, threat_model, objective, gate,
            gate_temperature, track_flips, seed,
        )  # fmt: skip

    def _block_from(self, ctx: _Context, x: Tensor) -> Tensor:
        """Sign descent on the attackers' trust logits from ``x`` (inside the budget set)."""
        assert ctx.view.trust_logits is not None
        alpha = 2.5 * self.epsilon / self.block_steps
        for _ in range(self.block_steps):
            with torch.enable_grad():
                m = x.detach().requires_grad_(True)
                low = (ctx.view.trust_logits(m) * ctx.att.to(m.dtype)).sum()
                (grad,) = torch.autograd.grad(low, m, allow_unused=True)
            grad = torch.zeros_like(m) if grad is None else torch.nan_to_num(grad)
            x = ctx.project(x - alpha * torch.sign(grad) * ctx.slots)
        return x

    def _block_candidate(self, ctx: _Context) -> tuple[Tensor, Tensor]:
        """``(x (B, N, D), blocked (B, N) bool)``: per attacker, the lower-trust end of two block searches."""
        assert ctx.view.trust is not None and ctx.view.predicted is not None and ctx.eta is not None
        start = ctx.start()
        away = torch.sign(start - ctx.view.predicted.to(start.dtype))
        away = torch.where(away == 0, torch.ones_like(away), away)
        ends = [self._block_from(ctx, start), self._block_from(ctx, ctx.project(start + 2 * self.epsilon * away))]
        with torch.no_grad():
            trusts = [ctx.view.trust(x) for x in ends]
        second = trusts[1] < trusts[0]  # (B, N)
        x = torch.where(second[..., None], ends[1], ends[0])
        trust = torch.where(second, trusts[1], trusts[0])
        return x, (trust < ctx.eta) & ctx.att & ctx.rows[:, None]

    def _attack(
        self, messages: Tensor, attacker_mask: Tensor, victim_logits_fn: VictimLogitsFn, comm_mask: Tensor
    ) -> tuple[Tensor, Tensor]:
        ctx = _Context(self, messages, attacker_mask, comm_mask)
        steer, score_t, found, _ = self._search(ctx, self.steps, self.alpha, self.restarts, self.penalty, self.margin)
        xb, blocked = self._block_candidate(ctx)
        sent, use_block = choose_block_or_steer(ctx, steer, found, score_t, xb, blocked)
        attacked = ctx.rows & (sent != ctx.clean).flatten(1).any(dim=1)
        if self.recording:
            self.stats.rows_feasible += int((attacked & ~use_block.any(dim=1)).sum())
            self.stats.rows_blocked_on_purpose += int((attacked & use_block.any(dim=1)).sum())
        return self._finish(ctx, sent, attacked, None)


def choose_block_or_steer(
    ctx: _Context, steer: Tensor, found: Tensor, score_steer: Tensor, block: Tensor, blocked: Tensor
) -> tuple[Tensor, Tensor]:
    """The hybrid's choice (step 3 of the module docstring).

    :param steer: ``(B, N, D)`` best trusted iterate (every attacker trusted where ``found``).
    :param found: ``(B,)`` rows with a trusted iterate; ``score_steer`` its score there.
    :param block: ``(B, N, D)`` block candidate; ``blocked`` ``(B, N)`` the attackers it gets blocked.
    :return: ``(sent (B, N, D), use_block (B, N) bool)``; a row with neither option sends the start point.
    """
    att = ctx.att & ctx.rows[:, None]
    fallback = ctx.start()
    all_blocked = ((blocked | ~ctx.att).all(dim=1)) & ctx.rows
    score_block, _, _ = ctx.hard_eval(torch.where(att[..., None], block, ctx.clean))
    # the row's starting choice: all steer or all blocked (as ``selective``)
    use_block = (all_blocked & (~found | (score_block > score_steer)))[:, None] & att
    base = torch.where(found[:, None, None], steer, fallback)
    sent = torch.where(use_block[..., None], block, base)
    n_att = int(att.sum(dim=1).max()) if bool(att.any()) else 0
    if n_att > 1 or not bool((all_blocked | found | ~ctx.rows).all()):  # per attacker (one attacker: the row choice)
        score = torch.where(use_block.any(dim=1), score_block, score_steer)
        score = torch.where(use_block.any(dim=1) | found, score, ctx.hard_eval(sent)[0])
        for j in range(att.shape[1]):
            slot = att[:, j]
            if not bool(slot.any()):
                continue
            # switch j to its other option: to "blocked" if it can be blocked, to "steer" if a trusted iterate exists
            to_block = slot & ~use_block[:, j] & blocked[:, j]
            to_steer = slot & use_block[:, j] & found
            switch = to_block | to_steer
            if not bool(switch.any()):
                continue
            trial_use = use_block.clone()
            trial_use[:, j] = torch.where(switch, ~use_block[:, j], use_block[:, j])
            trial = torch.where(trial_use[..., None], block, base)
            trial_score, _, _ = ctx.hard_eval(trial)
            better = switch & (trial_score > score)
            use_block[:, j] = torch.where(better, trial_use[:, j], use_block[:, j])
            sent = torch.where(better[:, None, None], trial, sent)
            score = torch.where(better, trial_score, score)
    return sent, use_block
