"""``worst_case``: a fixed ensemble of attacks, scored per episode by the worst member (issue 25).

Why: a defence is judged by the strongest attacker who knows it (Carlini & Wagner 2017; Athalye et al. 2018;
Tramer et al. 2020), reported as a per-sample worst case over a fixed ensemble (AutoAttack, Croce & Hein 2020). No
single attack dominates on every episode (issue 25: with a random attacker per episode ``adaptive_pgd`` and the
block-or-steer ``hybrid`` each win on different cells), so the worst case is taken *per episode*: every member plays
the same episodes (same seeds) and an episode counts as a success only if it succeeds under every member.

This module only says *which* attacks form the ensemble (:meth:`WorstCaseEnsemble.members`); the evaluation harness
plays them and combines the episodes (:mod:`sb3_trustcomm.evaluation.ensemble`). An ensemble is not a per-step
attack: :meth:`WorstCaseEnsemble.perturb` refuses, naming the harness.

Members at budget ``epsilon`` (the ``l_inf`` radius in the (-1, 1) message box, ``(0, 2]``):

* ``pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3``: the paper's PGD (eq. 1 and 2), at its own budget;
* ``pgd:epsilon=<e>,steps=10``: PGD at the ensemble's budget, attacking every step;
* ``adaptive_pgd:epsilon=<e>``: constrained white-box PGD (its defaults: restarts from the clean message, the ToM
  prediction and random points);
* ``mimic:epsilon=<e>``, ``selective:epsilon=<e>``, ``hybrid:epsilon=<e>``: the other white-box attacks on the gate;
* ``ablation_trigger:epsilon=<e>``: the attack on TrustCommRobust's sender ablation (:mod:`sb3_trustcomm.attacks.trigger`);
* ``nan`` and ``replay``: a non-finite message and a stale one (outside / without a budget).

The white-box members need a ToM predictor and TrustNet; on a policy without them (MAGIC, IC3Net, AME) the harness
skips them and names them in the result, before any episode is played.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from torch import Tensor

from sb3_trustcomm.attacks.adaptive import AdaptivePGDAttack, check_epsilon
from sb3_trustcomm.attacks.base import MessageAttack, VictimLogitsFn
from sb3_trustcomm.attacks.hybrid import HybridAttack
from sb3_trustcomm.attacks.mimic import MimicAttack, SelectiveAttack
from sb3_trustcomm.attacks.noise import NonFiniteAttack, ReplayAttack
from sb3_trustcomm.attacks.pgd import PGDAttack
from sb3_trustcomm.attacks.trigger import AblationTriggerAttack

__all__ = ["PAPER_PGD", "WorstCaseEnsemble"]

PAPER_PGD: dict[str, Any] = {"epsilon": 0.5, "alpha": 0.1, "steps": 10, "beta": 0.3}
"""The paper's PGD (the shipped evaluations' ``pgd(epsilon=0.5,alpha=0.1,steps=10,beta=0.3)``)."""

_MEMBERS: tuple[tuple[str, type[MessageAttack], Callable[[float], dict[str, Any]]], ...] = (
    ("pgd", PGDAttack, lambda e: dict(PAPER_PGD)),
    ("pgd", PGDAttack, lambda e: {"epsilon": e, "steps": 10}),
    ("adaptive_pgd", AdaptivePGDAttack, lambda e: {"epsilon": e}),
    ("mimic", MimicAttack, lambda e: {"epsilon": e}),
    ("selective", SelectiveAttack, lambda e: {"epsilon": e}),
    ("hybrid", HybridAttack, lambda e: {"epsilon": e}),
    ("ablation_trigger", AblationTriggerAttack, lambda e: {"epsilon": e}),
    ("nan", NonFiniteAttack, lambda e: {"value": "nan"}),
    ("replay", ReplayAttack, lambda e: {}),
)


def _cli(name: str, params: dict[str, Any]) -> str:
    inner = ",".join(f"{k}={v}" for k, v in params.items() if not (name == "nan" and k == "value"))
    return f"{name}:{inner}" if inner else name


class WorstCaseEnsemble(MessageAttack):
    """The fixed ensemble of the module docstring; evaluate it with :func:`sb3_trustcomm.evaluation.evaluate`.

    :param epsilon: the budget of the members that take one, in ``(0, 2]``.
    :param track_flips, seed: passed to every member (each member's generator is reseeded per seed block by the
        harness, as for a single attack).
    """

    name = "worst_case"
    #: played by the evaluation harness member by member, never attached to a policy
    per_episode_ensemble = True

    def __init__(self, epsilon: float = 0.5, track_flips: bool = True, seed: int | None = None) -> None:
        super().__init__(track_flips=track_flips, seed=seed)
        self.epsilon = check_epsilon(epsilon)

    def members(self) -> list[tuple[str, MessageAttack]]:
        """``(label, attack)`` per member, fresh instances in the fixed order; labels are ``--attack`` specs."""
        out = []
        for name, cls, params_of in _MEMBERS:
            params = params_of(self.epsilon)
            out.append((_cli(name, params), cls(**params, track_flips=self.track_flips, seed=self._seed)))
        return out

    def params(self) -> dict[str, Any]:
        return {"epsilon": self.epsilon, **super().params()}

    def perturb(
        self, messages: Tensor, attacker_mask: Tensor, victim_logits_fn: VictimLogitsFn, comm_mask: Tensor, view=None
    ) -> Tensor:
        """:raises TypeError: always; the ensemble is scored per episode by the evaluation harness."""
        raise TypeError(
            "attack 'worst_case' is an ensemble scored per episode: evaluate it with sb3_trustcomm.evaluation.evaluate "
            "(or `trustcomm evaluate --attack worst_case:epsilon=...`); it cannot be attached to a policy or trained "
            "against; pick one of its members instead"
        )

    __call__ = perturb
