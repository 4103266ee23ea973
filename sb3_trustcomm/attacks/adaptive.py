"""Adaptive white-box attacks on the trust gate: ``adaptive_pgd`` (and the shared machinery of ``mimic`` and
``selective`` in :mod:`sb3_trustcomm.attacks.mimic`).

Why (issue 13; Carlini & Wagner 2017, Athalye et al. 2018, Tramer et al. 2020): TrustComm blocks a sender when
``eta_j = f_Trust(m_j, m_ToM_j) < eta_trust`` and then the victims' logits no longer depend on ``m_j``. The bundled
PGD ignores TrustNet; once it is blocked its gradient is exactly 0 and it stays blocked (gradient masking). These
attacks know the defence through the policy's read-only :class:`~sb3_trustcomm.comm.view.CommView`.

``adaptive_pgd`` (constrained PGD, penalty on the trust logit, best *feasible* iterate)::

    J(m) = L(m) - lambda * sum_{j in attackers} relu(logit(eta_trust + margin) - f_Trust_logit(m_j, m_ToM_j))
    m^(k+1) = Proj_{B_inf(c, epsilon) ∩ [-1, 1]^D}( m^k + alpha * sgn(grad J(m^k)) )

* ``L`` is the victims' objective (``objective="worst"``: PGD's ``mean log pi(a_worst)``; ``"untargeted"``: ``-mean
  log pi(a_clean)``; ``"margin"``: ``mean max_{a != a_clean} z_a - z_{a_clean}`` on the logits), differentiated
  through the gate as chosen by ``gate`` (``hard``, ``bpda``, ``straight_through``, ``soft``; see
  :data:`~sb3_trustcomm.comm.view.GATE_MODES`);
* every iterate (the start included) is scored with the *real* (hard-gate) policy: ``score = victims whose greedy
  action changed + sigmoid(L)``; a row's iterate is *feasible* when every attacker of the row passes the gate
  (``eta_j >= eta_trust`` and valid). The best feasible iterate over all steps and ``restarts`` is sent (restart 0
  starts at the ball's centre, restart 1 at the projected ToM prediction, the others uniformly in the ball, from
  the attack's seeded generator);
* a row without any feasible iterate sends the start point (for ``threat_model="message"`` that is the clean
  message: the row counts as not attacked).

Threat models (``threat_model``), labelled in every result through the attack's params: ``"message"`` (default,
the issue's budget): ``|sent - clean|_inf <= epsilon``; ``"tom"``: ``|sent - m_ToM|_inf <= epsilon`` (a ball around
what the receivers expect; a different, not a weaker or stronger, threat model). Both intersect the message box
``[-1, 1]^D``. ``epsilon`` must lie in ``(0, 2]`` (the box's diameter).

Defaults (``objective="margin"``, ``gate="straight_through"``, 20 steps, 4 restarts: the clean message, the ToM
prediction and two random points) were chosen against the worst-case ensemble (:mod:`sb3_trustcomm.attacks.ensemble`;
measurements in ``docs/notes/worst-case-ensemble.md``): on the shipped TrustComm cells at epsilon 1.0 the random
restarts take LaneMerge-v2 s0 from 100 % to 97.1 % and the margin objective takes Intersection-v1 s1 from 41.2 % to
29.4 %, below the ``hybrid``'s 41.2 %. The earlier defaults (``objective="untargeted"``, 2 restarts, picked on a partly
trained LaneMerge checkpoint, where untargeted flipped about twice as many victim actions as ``"worst"``) are
``restarts=2,objective=untargeted``. The gate mode made little difference there, because the best iterates stay
trusted anyway.

Cost: ``restarts * (steps + 1)`` forward+backward passes of the communication step and as many TrustNet calls per
policy forward (measured in ``benchmarks/attack_cost.py``). Deterministic for a seed; ``restarts <= 2`` uses no
randomness at all, so only then does a vectorised evaluation (``n_envs > 1``) send the sequential run's messages.
Meant for evaluation; like PGD they work inside ``no_grad`` but not ``inference_mode``.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import Tensor

from sb3_trustcomm.attacks.base import MessageAttack, VictimLogitsFn, victim_mask
from sb3_trustcomm.attacks.pgd import pgd_objective, project_linf
from sb3_trustcomm.comm.view import GATE_MODES

__all__ = ["OBJECTIVES", "THREAT_MODELS", "AdaptivePGDAttack", "WhiteBoxAttack", "check_epsilon"]

THREAT_MODELS = ("message", "tom")
OBJECTIVES = ("worst", "untargeted", "margin")


def check_epsilon(epsilon: Any) -> float:
    """:raises ValueError: unless ``epsilon`` is a real number in ``(0, 2]`` (the (-1, 1) message box's diameter)."""
    if isinstance(epsilon, bool) or not isinstance(epsilon, int | float) or not (0.0 < float(epsilon) <= 2.0):
        raise ValueError(f"epsilon must be in (0, 2] (an l_inf radius in the (-1, 1) message box), got epsilon={epsilon!r}")
    return float(epsilon)


def _check_int(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{name} must be an int >= {low}, got {name}={value!r}")
    return int(value)


def _check_choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ValueError(f"{name} must be one of {choices}, got {name}={value!r}")
    return str(value)


class _Context:
    """Per-call tensors shared by the white-box attacks (B rows, N agents, D message dim)."""

    def __init__(self, attack: WhiteBoxAttack, messages: Tensor, attacker_mask: Tensor, comm_mask: Tensor) -> None:
        view = attack._view
        assert view is not None
        self.view = view
        self.clean = messages.detach()
        self.att = attacker_mask
        self.victims = victim_mask(attacker_mask, comm_mask)
        self.rows = self.victims.any(dim=1)  # rows where an attack can matter
        self.slots = (attacker_mask & self.rows[:, None])[..., None].to(self.clean.dtype)  # (B, N, 1)
        if attack.threat_model == "tom":
            assert view.predicted is not None
            self.center = torch.where(attacker_mask[..., None], view.predicted.to(self.clean.dtype), self.clean)
        else:
            self.center = self.clean
        self.epsilon = attack.epsilon
        self.band = self._consistency_band(view) if view.tom_radius is not None else None
        with torch.no_grad():
            self.clean_logits = view.victim_logits(self.clean).detach()
        self.clean_actions = self.clean_logits.argmax(dim=-1)
        self.targets = self.clean_logits.argmin(dim=-1) if attack.objective == "worst" else self.clean_actions
        self.sign = 1.0 if attack.objective == "worst" else -1.0
        self.kind = attack.objective
        self.eta = view.eta_trust

    def _consistency_band(self, view) -> tuple[Tensor, Tensor]:
        """Per entry ``[lo, hi]``: the budget box's part that a ToM consistency bound (``view.tom_radius``, the
        receiver projects every message onto ``m_ToM +- r``) passes unchanged, or, where the two boxes are disjoint,
        the budget box's point nearest the band (every budget message is received as the same band edge there). Any
        budget message and its clamp into ``[lo, hi]`` are received identically, so searching the band loses nothing
        and keeps the gradient (outside the band the projection's gradient is 0)."""
        assert view.predicted is not None and view.tom_radius is not None
        lo_ball = (self.center - self.epsilon).clamp(min=-1.0)
        hi_ball = (self.center + self.epsilon).clamp(max=1.0)
        m_tom = view.predicted.to(self.clean.dtype)
        lo = torch.minimum(torch.maximum(lo_ball, m_tom - view.tom_radius), hi_ball)
        hi = torch.maximum(torch.minimum(hi_ball, m_tom + view.tom_radius), lo_ball)
        return lo, hi

    def project(self, x: Tensor) -> Tensor:
        """Into the budget set (attacker slots of attackable rows only; everything else stays clean); against a
        ToM consistency bound, into the band of :meth:`_consistency_band`."""
        inside = project_linf(x, self.center, self.epsilon)
        if self.band is not None:
            inside = torch.minimum(torch.maximum(inside, self.band[0]), self.band[1])
        return torch.where(self.slots.bool(), inside, self.clean)

    def start(self) -> Tensor:
        return self.project(self.center)

    def objective(self, logits: Tensor) -> Tensor:
        """``(B,)`` victims' objective ``L`` (ascended)."""
        if self.kind == "margin":  # Carlini-Wagner margin: best other logit minus the clean greedy action's
            clean = logits.gather(-1, self.clean_actions[..., None]).squeeze(-1)
            mine = torch.nn.functional.one_hot(self.clean_actions, logits.shape[-1]).bool()
            other = logits.masked_fill(mine, -torch.inf).amax(dim=-1)
            w = self.victims.to(logits.dtype)
            return ((other - clean) * w).sum(dim=1) / w.sum(dim=1).clamp(min=1.0)
        return self.sign * pgd_objective(logits, self.targets, self.victims)

    def score(self, logits: Tensor) -> Tensor:
        """``(B,)`` flips + sigmoid(L): how much the real policy's victims are hurt."""
        flips = ((logits.argmax(dim=-1) != self.clean_actions) & self.victims).sum(dim=1).to(logits.dtype)
        return flips + torch.sigmoid(self.objective(logits))

    def passes(self, x: Tensor) -> Tensor:
        """``(B,)`` bool: every attacker of the row passes the hard gate with messages ``x``."""
        if self.view.trust is None or self.eta is None:
            return torch.ones_like(self.rows)
        with torch.no_grad():
            trusted = self.view.trust(x) >= self.eta
        return (trusted | ~self.att).all(dim=1)

    def hard_eval(self, x: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """``(score (B,), passes (B,), logits (B, N, A))`` of ``x`` under the real policy (no gradient)."""
        with torch.no_grad():
            logits = self.view.victim_logits(x).detach()
        return self.score(logits), self.passes(x), logits


class WhiteBoxAttack(MessageAttack):
    """Base of the attacks that read the policy's :class:`CommView`; validates the shared parameters.

    :param epsilon: l_inf budget in ``(0, 2]``.
    :param threat_model: ``"message"`` (ball around the clean message) or ``"tom"`` (ball around the ToM prediction).
    :param objective: ``"worst"`` (raise the victims' worst clean action), ``"untargeted"`` (lower their clean
        greedy action) or ``"margin"`` (Carlini-Wagner: raise the best other action's logit above the clean greedy
        one's, which is what flips a greedy victim).
    :param gate: how gradients cross the trust gate (:data:`GATE_MODES`).
    :param gate_temperature: ``T`` of the soft gate (``straight_through`` / ``soft``), > 0.
    """

    white_box = True
    requires: frozenset[str] = frozenset({"trust", "trust_logits", "eta_trust", "predicted"})

    def __init__(
        self,
        epsilon: float = 0.5,
        threat_model: str = "message",
        objective: str = "worst",
        gate: str = "straight_through",
        gate_temperature: float = 0.05,
        track_flips: bool = True,
        seed: int | None = None,
    ) -> None:
        super().__init__(track_flips=track_flips, seed=seed)
        self.epsilon = check_epsilon(epsilon)
        self.threat_model = _check_choice("threat_model", threat_model, THREAT_MODELS)
        self.objective = _check_choice("objective", objective, OBJECTIVES)
        self.gate = _check_choice("gate", gate, GATE_MODES)
        if isinstance(gate_temperature, bool) or not float(gate_temperature) > 0:
            raise ValueError(f"gate_temperature must be > 0, got gate_temperature={gate_temperature!r}")
        self.gate_temperature = float(gate_temperature)

    def params(self) -> dict[str, Any]:
        return {
            "epsilon": self.epsilon,
            "threat_model": self.threat_model,
            "objective": self.objective,
            "gate": self.gate,
            "gate_temperature": self.gate_temperature,
            **super().params(),
        }

    def _gradient(self, ctx: _Context, x: Tensor, penalty: float, margin: float) -> tuple[Tensor, Tensor]:
        """``(grad J at x (B, N, D), forward logits (B, N, A))``; the logits are the real policy's unless
        ``gate == "soft"``."""
        with torch.enable_grad():
            m = x.detach().requires_grad_(True)
            logits = ctx.view.victim_logits(m, gate=self.gate, temperature=self.gate_temperature)
            j = ctx.objective(logits).sum()
            if penalty > 0 and ctx.view.trust_logits is not None and ctx.eta is not None:
                target = math.log((p := min(max(ctx.eta + margin, 1e-4), 1 - 1e-4)) / (1 - p))
                shortfall = torch.relu(target - ctx.view.trust_logits(m)) * ctx.att.to(m.dtype)
                j = j - penalty * shortfall.sum()
            if not j.requires_grad:
                return torch.zeros_like(m), logits.detach()
            (grad,) = torch.autograd.grad(j, m, allow_unused=True)
        return (torch.zeros_like(m) if grad is None else torch.nan_to_num(grad)), logits.detach()

    def _search(self, ctx: _Context, steps: int, alpha: float, restarts: int, penalty: float, margin: float):
        """Constrained PGD; returns ``(best feasible x, its score, found (B,) bool, its hard logits)``."""
        best = ctx.start()
        best_score = torch.full_like(ctx.rows, -math.inf, dtype=ctx.clean.dtype)
        best_logits = ctx.clean_logits.clone()
        found = torch.zeros_like(ctx.rows)
        for r in range(restarts):
            x = ctx.start()
            if r == 1 and ctx.view.predicted is not None:  # the ToM prediction (projected): trusted by design
                x = ctx.project(ctx.view.predicted.to(x.dtype))
            elif r > 1:
                u = torch.rand(x.shape, generator=self.generator(x.device), device=x.device, dtype=x.dtype)
                x = ctx.project(x + (2 * u - 1) * self.epsilon)
            for k in range(steps + 1):
                if k < steps:
                    grad, logits = self._gradient(ctx, x, penalty, margin)
                    if self.gate == "soft":
                        with torch.no_grad():
                            logits = ctx.view.victim_logits(x).detach()
                    score, ok = ctx.score(logits), ctx.passes(x)
                else:
                    score, ok, logits = ctx.hard_eval(x)
                better = ok & ctx.rows & (score > best_score)
                best = torch.where(better[:, None, None], x, best)
                best_logits = torch.where(better[:, None, None], logits, best_logits)
                best_score = torch.where(better, score, best_score)
                found = found | better
                if k < steps:
                    x = ctx.project(x + alpha * torch.sign(grad) * ctx.slots)
        return best, best_score, found, best_logits

    def _finish(self, ctx: _Context, sent: Tensor, attacked: Tensor, sent_logits: Tensor | None) -> tuple[Tensor, Tensor]:
        if self.recording and self.track_flips:
            self._flip_logits = (ctx.clean_logits, sent_logits)
        return sent, attacked


class AdaptivePGDAttack(WhiteBoxAttack):
    """Constrained PGD that keeps the attacker trusted (see the module docstring).

    :param steps: sign steps per restart (>= 1).
    :param alpha: step size; default ``2.5 * epsilon / steps``.
    :param restarts: >= 1 (default 4); restart 0 starts at the centre, restart 1 at the projected ToM prediction
        (trusted by design), the others at a uniform point of the ball (seeded); 2 is the earlier default.
    :param penalty: ``lambda`` >= 0 on the trust-logit shortfall.
    :param margin: the penalty aims at ``eta_trust + margin`` (feasibility itself is the exact gate), in [0, 1).
    :param epsilon, threat_model, objective, gate, gate_temperature: see :class:`WhiteBoxAttack`.
    """

    name = "adaptive_pgd"

    def __init__(
        self,
        epsilon: float = 0.5,
        steps: int = 20,
        alpha: float | None = None,
        restarts: int = 4,
        penalty: float = 10.0,
        margin: float = 0.05,
        threat_model: str = "message",
        objective: str = "margin",
        gate: str = "straight_through",
        gate_temperature: float = 0.05,
        track_flips: bool = True,
        seed: int | None = None,
    ) -> None:
        super().__init__(epsilon, threat_model, objective, gate, gate_temperature, track_flips, seed)
        self.steps = _check_int("steps", steps, 1)
        self.restarts = _check_int("restarts", restarts, 1)
        if alpha is None:
            alpha = 2.5 * self.epsilon / self.steps
        if isinstance(alpha, bool) or not float(alpha) > 0:
            raise ValueError(f"alpha must be > 0, got alpha={alpha!r}")
        if isinstance(penalty, bool) or not float(penalty) >= 0:
            raise ValueError(f"penalty must be >= 0, got penalty={penalty!r}")
        if isinstance(margin, bool) or not 0.0 <= float(margin) < 1.0:
            raise ValueError(f"margin must be in [0, 1), got margin={margin!r}")
        self.alpha, self.penalty, self.margin = float(alpha), float(penalty), float(margin)
        self.stochastic = self.restarts > 2

    def params(self) -> dict[str, Any]:
        return {
            "steps": self.steps,
            "alpha": self.alpha,
            "restarts": self.restarts,
            "penalty": self.penalty,
            "margin": self.margin,
            **super().params(),
        }

    def _attack(
        self, messages: Tensor, attacker_mask: Tensor, victim_logits_fn: VictimLogitsFn, comm_mask: Tensor
    ) -> tuple[Tensor, Tensor]:
        ctx = _Context(self, messages, attacker_mask, comm_mask)
        best, _, found, best_logits = self._search(ctx, self.steps, self.alpha, self.restarts, self.penalty, self.margin)
        start = ctx.start()
        sent = torch.where(found[:, None, None], best, start)
        attacked = ctx.rows & (sent != ctx.clean).flatten(1).any(dim=1)
        if self.recording:
            self.stats.rows_feasible += int((found & attacked).sum())
        sent_logits = torch.where(found[:, None, None], best_logits, ctx.clean_logits)
        # rows that send a start point other than the clean message had no hard forward of it
        exact = bool((found | (start == ctx.clean).flatten(1).all(dim=1)).all())
        return self._finish(ctx, sent, attacked, sent_logits if exact else None)
