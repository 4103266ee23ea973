"""PGD l_inf message attack (paper eq. 1) with the when-to-attack rule (eq. 2).

How to attack (eq. 1)::

    m^(k+1) = Proj_{B_inf(m, epsilon) ∩ [-1, 1]^D} ( m^k + alpha * sgn( grad_{m^k} L(theta, m^k, h) ) ),   k < K

* ``m`` is the attacker's clean message, ``epsilon`` the l_inf budget in the message range (-1, 1), ``alpha`` the
  step size, ``K = steps``. The projection is onto the intersection of the epsilon ball around the clean message and
  the message range [-1, 1] (both are boxes, so it is an element-wise clamp to
  ``[max(m - epsilon, -1), min(m + epsilon, 1)]``).
* ``L`` (:func:`pgd_objective`, ascended): the paper's "cross-entropy loss that maximises the probability of the
  worst possible actions". For each victim ``i`` (a non-attacker that receives from an attacker within
  ``comm_mask``), the worst action is ``a_i^worst = argmin_a pi_i(a | clean messages)``, and
  ``L = mean_i log pi_i(a_i^worst | m) = -mean_i CE(pi_i(. | m), a_i^worst)``. The gradient flows through the real
  policy (``victim_logits_fn``: sanitation, trust, scheduling, GAT, actor head), computed under
  ``torch.enable_grad()`` so it works inside SB3's ``no_grad`` rollouts and ``predict``. Only attacker rows move.

When to attack (eq. 2)::

    c_i = max_a pi_i(a | o_i, m_rec,i) - min_a pi_i(a | o_i, m_rec,i)

computed on the victims' *clean* policies. A batch row (one env step) is attacked only when the row statistic
``c > beta``. With several victims in a row, ``beta_reduce`` chooses the statistic:

* ``"max"`` (default): attack when **any** victim is decisive (max over victims of ``c_i``). The attacker's single
  message reaches all its victims at once, so one decisive victim makes the step worth attacking;
* ``"mean"``: attack when the victims are decisive **on average** (mean over victims of ``c_i``).

Rows that are not attacked (``c <= beta``, no victim, no attacker) keep the clean messages *exactly*; the fraction
of steps attacked is in :attr:`MessageAttack.stats` (``fraction_attacked``).

Determinism: PGD is deterministic by default (``random_start=False``). SB3 collects rollouts under ``no_grad`` and
recomputes the forward (including this attack) in ``train()``; a random start would draw a *different* adversarial
message there, so PPO's ``old_log_prob`` would not match and the first-minibatch ratio would not be exactly 1.
Enable ``random_start`` only for evaluation (it uses the attack's own seeded generator, never the global RNG).

Gradients in ``train()``: the sent attacker message is ``m + stopgrad(m_adv - m)``, so the learning signal reaches the
attacker's message head as if its clean message had been sent (straight-through); the PGD direction itself is
treated as part of the environment.
"""

from __future__ import annotations

from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor

from sb3_trustcomm.attacks.base import MessageAttack, VictimLogitsFn, check_action_index, victim_mask

__all__ = ["PGDAttack", "pgd_objective", "policy_disparity", "project_linf"]

BETA_REDUCTIONS = ("max", "mean")


def policy_disparity(logits: Tensor) -> Tensor:
    """Eq. 2: ``c = max_a pi(a) - min_a pi(a)`` with ``pi = softmax(logits)``.

    :param logits: ``(..., A)`` action logits.
    :return: ``(...)`` in [0, 1].
    """
    probs = torch.softmax(logits.float(), dim=-1)
    return probs.amax(dim=-1) - probs.amin(dim=-1)


def pgd_objective(logits: Tensor, worst_actions: Tensor, victims: Tensor) -> Tensor:
    """Per-row attack objective ``L`` (ascended by PGD): mean over victims of ``log pi_i(a_i^worst)``.

    Equal to minus the cross-entropy between the victims' policies and their worst actions, so ascending it raises
    the probability of the worst actions.

    :param logits: ``(B, N, A)`` victim action logits.
    :param worst_actions: ``(B, N)`` long, target (worst) action per agent.
    :param victims: ``(B, N)`` bool, which agents count.
    :return: ``(B,)``; 0 for rows without victims.
    """
    log_probs = F.log_softmax(logits, dim=-1)
    picked = log_probs.gather(-1, worst_actions.long()[..., None]).squeeze(-1)  # (B, N)
    w = victims.to(picked.dtype)
    return (picked * w).sum(dim=1) / w.sum(dim=1).clamp(min=1.0)


def project_linf(m: Tensor, clean: Tensor, epsilon: float, low: float = -1.0, high: float = 1.0) -> Tensor:
    """Project ``m`` onto ``{x : |x - clean|_inf <= epsilon} ∩ [low, high]^D`` (element-wise clamp).

    If ``clean`` itself lies outside ``[low, high]`` by more than ``epsilon`` the intersection is empty; the result is
    then the point of ``[low, high]`` nearest to the ball.
    """
    lo = torch.clamp(clean - epsilon, min=low)
    hi = torch.clamp(clean + epsilon, max=high)
    hi = torch.maximum(hi, lo)
    return torch.minimum(torch.maximum(m, lo), hi)


class PGDAttack(MessageAttack):
    """l_inf PGD on the attackers' messages (eq. 1) gated by the when-to-attack rule (eq. 2). See module docstring.

    :param epsilon: l_inf budget around the clean message, in message units (messages live in (-1, 1)); >= 0.
    :param alpha: step size; default ``2.5 * epsilon / steps`` (Madry et al.'s rule, reaches the ball's surface).
    :param steps: number of PGD iterations ``K`` (>= 1).
    :param beta: when-to-attack threshold on ``c`` (eq. 2), in [0, 1]; 0 attacks whenever a victim has any
        preference. A row is attacked when ``c > beta`` (strict).
    :param beta_reduce: ``"max"`` (any victim decisive) or ``"mean"`` (victims decisive on average).
    :param random_start: start from a uniform point of the epsilon ball (breaks PPO's ratio during training; off by
        default, see module docstring).
    :param track_flips: measure the victims' argmax-action flip rate (one extra forward per call).
    :param seed: seed of the random start's generator.
    :param target_action: ``None`` (the paper's rule: each victim's least likely clean action) or one action index
        that every victim is pushed towards (a targeted attack, e.g. the fastest speed step; for measuring which of
        the victims' decisions an attacker can make harmful, not part of the paper's protocol).
    :raises ValueError: naming any out-of-range parameter.
    """

    name = "pgd"

    def __init__(
        self,
        epsilon: float = 0.2,
        alpha: float | None = None,
        steps: int = 10,
        beta: float = 0.0,
        beta_reduce: str = "max",
        random_start: bool = False,
        track_flips: bool = True,
        seed: int | None = None,
        target_action: int | None = None,
    ) -> None:
        super().__init__(track_flips=track_flips, seed=seed)
        check_action_index("target_action", target_action)
        if not (float(epsilon) >= 0.0):
            raise ValueError(f"epsilon must be >= 0, got epsilon={epsilon!r}")
        if isinstance(steps, bool) or int(steps) != steps or int(steps) < 1:
            raise ValueError(f"steps must be an int >= 1, got steps={steps!r}")
        if alpha is None:
            alpha = 2.5 * float(epsilon) / int(steps)
        if not (float(alpha) >= 0.0):
            raise ValueError(f"alpha must be >= 0, got alpha={alpha!r}")
        if not (0.0 <= float(beta) <= 1.0):
            raise ValueError(f"beta must be in [0, 1] (c = max pi - min pi is), got beta={beta!r}")
        if beta_reduce not in BETA_REDUCTIONS:
            raise ValueError(f"beta_reduce must be one of {BETA_REDUCTIONS}, got beta_reduce={beta_reduce!r}")
        self.epsilon = float(epsilon)
        self.alpha = float(alpha)
        self.steps = int(steps)
        self.beta = float(beta)
        self.beta_reduce = beta_reduce
        self.random_start = bool(random_start)
        self.stochastic = self.random_start
        self.target_action = target_action
        #: (B,) row statistic c of the last call (NaN for rows without victims); for inspection and tests
        self.last_c: Tensor | None = None
        #: (B,) bool rows attacked in the last call
        self.last_attacked_rows: Tensor | None = None

    def params(self) -> dict[str, Any]:
        return {
            "epsilon": self.epsilon,
            "alpha": self.alpha,
            "steps": self.steps,
            "beta": self.beta,
            "beta_reduce": self.beta_reduce,
            "random_start": self.random_start,
            **super().params(),
            **({} if self.target_action is None else {"target_action": self.target_action}),
        }

    def row_disparity(self, clean_logits: Tensor, victims: Tensor) -> Tensor:
        """``(B,)`` row statistic of eq. 2 over the victims (``beta_reduce``); NaN where a row has no victim."""
        c = policy_disparity(clean_logits)  # (B, N)
        if self.beta_reduce == "max":
            row = torch.where(victims, c, torch.full_like(c, -1.0)).amax(dim=1)
        else:
            w = victims.to(c.dtype)
            row = (c * w).sum(dim=1) / w.sum(dim=1).clamp(min=1.0)
        return torch.where(victims.any(dim=1), row, torch.full_like(row, float("nan")))

    def _attack(
        self, messages: Tensor, attacker_mask: Tensor, victim_logits_fn: VictimLogitsFn, comm_mask: Tensor
    ) -> tuple[Tensor, Tensor]:
        if torch.is_inference_mode_enabled():
            raise RuntimeError("PGDAttack needs autograd; it cannot run under torch.inference_mode() (use torch.no_grad())")
        victims = victim_mask(attacker_mask, comm_mask)
        clean = messages.detach()
        slots = attacker_mask[..., None].to(clean.dtype)  # (B, N, 1): only attacker rows may move
        attacked_rows = torch.zeros(clean.shape[0], dtype=torch.bool, device=clean.device)
        clean_logits: Tensor | None = None
        worst = victims_t = None
        adv = clean.clone()
        with torch.enable_grad():
            if self.random_start:
                with torch.no_grad():
                    clean_logits = victim_logits_fn(clean).detach()
                worst, victims_t, attacked_rows, slots = self._gate(clean_logits, victims, slots)
                if bool(attacked_rows.any()):
                    u = torch.rand(clean.shape, generator=self.generator(clean.device), device=clean.device)
                    adv = project_linf(clean + (2 * u - 1) * self.epsilon * slots, clean, self.epsilon)
            for _ in range(self.steps):
                m = adv.detach().requires_grad_(True)
                logits = victim_logits_fn(m)
                if clean_logits is None:  # the first step starts at the clean message: reuse its forward
                    clean_logits = logits.detach()
                    worst, victims_t, attacked_rows, slots = self._gate(clean_logits, victims, slots)
                if not bool(attacked_rows.any()):
                    break
                if not logits.requires_grad:
                    raise RuntimeError(
                        "victim_logits_fn returned logits that do not require grad: the policy must compute them "
                        "differentiably from the messages passed in (no detach / no_grad inside)"
                    )
                objective = pgd_objective(logits, worst, victims_t).sum()
                (grad,) = torch.autograd.grad(objective, m, allow_unused=True)
                if grad is None:  # the messages do not influence the victims at all
                    grad = torch.zeros_like(m)
                step = self.alpha * torch.sign(torch.nan_to_num(grad.detach())) * slots
                adv = project_linf(adv.detach() + step, clean, self.epsilon)
        self.last_c = self.row_disparity(clean_logits, victims) if clean_logits is not None else None
        self.last_attacked_rows = attacked_rows
        if self.recording and self.track_flips and clean_logits is not None:
            self._flip_logits = (clean_logits, None)
        # straight-through: forward value exactly adv, gradient w.r.t. the clean message = identity
        sent = adv + (messages - clean) if messages.requires_grad else adv
        return sent, attacked_rows

    def _gate(self, clean_logits: Tensor, victims: Tensor, slots: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """Apply eq. 2: returns worst actions (B, N), victims of attacked rows (B, N), attacked rows (B,), and the
        (B, N, 1) mask of message slots allowed to move (attackers of attacked rows)."""
        if self.target_action is None:
            worst = clean_logits.argmin(dim=-1)
        elif self.target_action >= clean_logits.shape[-1]:
            raise ValueError(
                f"target_action={self.target_action} is not an action of this policy ({clean_logits.shape[-1]} actions)"
            )
        else:
            worst = torch.full(clean_logits.shape[:-1], self.target_action, dtype=torch.long, device=clean_logits.device)
        row_c = self.row_disparity(clean_logits, victims)
        attacked_rows = victims.any(dim=1) & (torch.nan_to_num(row_c, nan=-1.0) > self.beta)
        victims_t = victims & attacked_rows[:, None]
        slots = slots * attacked_rows[:, None, None].to(slots.dtype)
        return worst, victims_t, attacked_rows, slots
