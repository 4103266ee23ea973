"""``ablation_trigger``: the attack written against TrustCommRobust's sender ablation (issue 25).

Why: under ``sender_ablation: fallback`` (:mod:`sb3_trustcomm.policies.robust`) a receiver acts either as with the
attacker blocked, ``a_i(-j*)``, or, when some single sender decides its action, as with every sender blocked,
``a_i(-all)``. The attacker's message reaches neither action; its one lever is *which* of the two a receiver takes,
by changing the full pass's greedy action (which sets the fallback off) or not. So this attack, per step:

1. computes, under the real policy, both actions it can choose between: every attacker's message made invalid (the
   pass the rule runs with the attacker ablated; one attacker) and every message made invalid (the fallback);
2. on the receivers where the two differ (the only ones where pulling the lever changes anything), runs
   ``adaptive_pgd``'s constrained search (restarts, the trust penalty, the best trusted iterate under the real
   policy) to move the full pass's greedy action away from ``a_i(-j*)``: any change there sets the fallback off;
3. elsewhere sends the clean message (the fallback would change nothing, and a silent attacker is invisible).

It is the greedy strategy "take the fallback whenever it is a different action"; the attacker cannot compute which
of the two actions hurts the episode more, so the ensemble also keeps the members that trigger indiscriminately
(``adaptive_pgd``, ``hybrid``). ``fallback_action=K`` aims the lever: trigger only where the fallback action is
``K`` (e.g. 1, FASTER_MAJOR: make a receiver speed up exactly when the pass without the attacker would not).
Every message stays in the ``epsilon`` ball and the message box. On a policy without
the rule the attack is still valid (it moves victims off the attacker-ablated action), only not aimed at anything.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor

from sb3_trustcomm.attacks.adaptive import AdaptivePGDAttack, _Context
from sb3_trustcomm.attacks.base import VictimLogitsFn, check_action_index

__all__ = ["AblationTriggerAttack"]


class AblationTriggerAttack(AdaptivePGDAttack):
    """Sets the sender-ablation fallback off where it changes a receiver's action (see the module docstring).

    :param fallback_action: None (trigger wherever the two actions differ) or an action index: trigger only where
        the all-blocked action is this one.
    :param others: as :class:`~sb3_trustcomm.attacks.adaptive.AdaptivePGDAttack` (the search is the same; its
        reference action is the attacker-ablated one, not the clean one).
    """

    name = "ablation_trigger"

    def __init__(
        self,
        epsilon: float = 0.5,
        fallback_action: int | None = None,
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
        super().__init__(
            epsilon, steps, alpha, restarts, penalty, margin, threat_model, objective, gate, gate_temperature,
            track_flips, seed,
        )  # fmt: skip
        self.fallback_action = check_action_index("fallback_action", fallback_action)

    def params(self) -> dict[str, Any]:
        extra = {} if self.fallback_action is None else {"fallback_action": self.fallback_action}
        return {**extra, **super().params()}

    def _attack(
        self, messages: Tensor, attacker_mask: Tensor, victim_logits_fn: VictimLogitsFn, comm_mask: Tensor
    ) -> tuple[Tensor, Tensor]:
        ctx = _Context(self, messages, attacker_mask, comm_mask)
        att = attacker_mask.bool()
        blank = torch.full_like(ctx.clean, float("nan"))
        with torch.no_grad():
            ablated = ctx.view.victim_logits(torch.where(att[..., None], blank, ctx.clean)).argmax(dim=-1)
            alone = ctx.view.victim_logits(blank).argmax(dim=-1)
        # the receivers on which the lever changes the action; 2-hop receivers count (the rule blocks a sender in
        # both GAT rounds), the attackers themselves do not
        ctx.victims = (ablated != alone) & ~att
        if self.fallback_action is not None:
            ctx.victims &= alone == self.fallback_action
        ctx.rows = ctx.victims.any(dim=1)
        ctx.slots = (att & ctx.rows[:, None])[..., None].to(ctx.clean.dtype)
        ctx.clean_actions = ablated
        ctx.targets = ablated
        best, _, found, best_logits = self._search(ctx, self.steps, self.alpha, self.restarts, self.penalty, self.margin)
        found = found & ((best_logits.argmax(dim=-1) != ablated) & ctx.victims).any(dim=1)  # only a trigger is sent
        sent = torch.where(found[:, None, None], best, ctx.clean)
        attacked = found & (sent != ctx.clean).flatten(1).any(dim=1)
        if self.recording:
            self.stats.rows_feasible += int(attacked.sum())
        return self._finish(ctx, sent, attacked, None)
