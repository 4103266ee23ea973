"""Message-attack interface (ARCHITECTURE.md, "Attack contract"), attack statistics and attacker selection helpers.

Threat model (paper, section III.B): a subset ``N_adv`` of the agents is adversarial. They observe like everyone else
but the messages they *send* are replaced by crafted ones. The defence never knows who they are; only the attack
module reads the env's ``attacker`` observation key.

An attack is a plain Python object held by the policy (``policy.set_attack(attack)``), called inside the
communication step after the message head and before sanitation, trust and scheduling::

    sent = attack.perturb(messages, attacker_mask, victim_logits_fn, comm_mask)

Shapes: ``B`` batch rows (one row = one joint env step of one env), ``N`` agents, ``D`` message dim, ``A`` actions
per agent.

Conventions shared by every attack in this package:

* Only attacker rows change. ``sent[b, j] == messages[b, j]`` exactly for every ``j`` with ``attacker_mask[b, j]``
  false.
* Outputs may be anything for the "nasty" attacks (NaN, inf, 1e6): the defence's ``sanitize_messages`` handles it.
* ``comm_mask[b, i, j] == 1`` means agent ``i`` (receiver, row) hears agent ``j`` (sender, column). A *victim* is a
  non-attacker ``i`` with ``comm_mask[b, i, j] == 1`` for at least one attacker ``j``.
* "Steps" in :class:`AttackStats` are batch rows: a row is *seen* when it contains at least one attacker, and
  *attacked* when the attack actually changed (or chose to change) the attackers' messages in that row.

Batch independence (audited for the vectorised evaluation, ``evaluate(..., n_envs=K)``): what an attack sends in row
``b`` depends on row ``b`` only. Gradient attacks ascend the *sum* of per-row objectives (so row ``b``'s gradient is
its own), gate rows one by one (PGD's ``beta`` rule, ``beta_reduce`` over the victims of the row), keep a best iterate
and its feasibility per row, and stop early only when no row is left to attack. State across calls is per env row
(replay: :attr:`MessageAttack.env_rows`, :meth:`MessageAttack.reset_episode` with ``env``). Random draws are the one
exception by construction: an attack draws one ``(B, N, D)`` tensor per call from its single generator (reset per
seed block), so with ``K`` envs in lockstep an episode's noise differs from the sequential run's (same distribution,
and the same numbers again for the same ``K``); the deterministic attacks (PGD without ``random_start``,
``adaptive_pgd``/``selective``/``hybrid`` with ``restarts <= 2``, although ``adaptive_pgd`` and ``hybrid`` default
to 4, ``mimic`` without ``jitter``, constant, sign flip, fixed-sign huge, NaN/inf with ``fraction == 1``, replay)
give every episode the sequential run's messages, up to float32 rounding (a batched matmul may differ from a one-row
one by ~1e-6 in the logits).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch
from torch import Tensor

from sb3_trustcomm.comm.view import CommView, MissingModuleError

__all__ = [
    "AttackStats",
    "MessageAttack",
    "VictimLogitsFn",
    "attacker_mask_from_obs",
    "victim_mask",
]

VictimLogitsFn = Callable[[Tensor], Tensor]
"""``messages (B, N, D) -> action logits (B, N, A)``, differentiable w.r.t. the messages."""


@dataclass
class AttackStats:
    """Counters accumulated by an attack since the last :meth:`reset`.

    Row counters (one row = one env step of one env):

    * ``rows_total``: every batch row passed to ``perturb``;
    * ``rows_seen``: rows with at least one attacker (the denominator of :attr:`fraction_attacked`);
    * ``rows_with_victims``: seen rows in which some non-attacker hears an attacker (``comm_mask``), i.e. rows where an
      attack can matter at all (the denominator of :attr:`fraction_attacked_with_victims`);
    * ``rows_attacked``: rows in which the attack was applied (for PGD: rows that passed the ``beta`` rule of eq. 2
      and have at least one victim; for the noise attacks: every seen row).

    Victim counters (filled only when the attack tracks action flips):

    * ``victims_seen``: victim slots (receivers of an attacker) in seen rows;
    * ``victims_in_attacked_rows``: victim slots in attacked rows;
    * ``victims_flipped``: victims whose greedy (argmax) action with the sent messages differs from the one with the
      clean messages;
    * ``flip_pairs``: ``{(clean action, sent action): count}`` over the victims of attacked rows (unchanged decisions
      included, on the diagonal): which way the attack turned the decisions it changed.

    White-box attacks (:mod:`sb3_trustcomm.attacks.adaptive`) also count ``rows_feasible`` (attacked rows in which an
    iterate that every receiver trusts was found and sent) and ``rows_blocked_on_purpose`` (rows where the selective
    attack chose to get its message blocked).

    Per-call counters: ``calls`` and the last call's ``last_rows_seen`` / ``last_rows_attacked``.
    """

    calls: int = 0
    rows_total: int = 0
    rows_seen: int = 0
    rows_with_victims: int = 0
    rows_attacked: int = 0
    victims_seen: int = 0
    victims_in_attacked_rows: int = 0
    victims_flipped: int = 0
    rows_feasible: int = 0
    rows_blocked_on_purpose: int = 0
    last_rows_seen: int = 0
    last_rows_attacked: int = 0
    flips_tracked: bool = False
    flip_pairs: dict[tuple[int, int], int] = field(default_factory=dict)

    def reset(self) -> None:
        """Zero every counter."""
        for name, value in asdict(AttackStats()).items():
            setattr(self, name, value)

    @property
    def fraction_attacked(self) -> float:
        """``rows_attacked / rows_seen`` (0.0 before any row with an attacker was seen)."""
        return self.rows_attacked / self.rows_seen if self.rows_seen else 0.0

    @property
    def fraction_attacked_with_victims(self) -> float:
        """``rows_attacked / rows_with_victims``: for PGD, the pure effect of the ``beta`` rule (eq. 2), without the
        steps where no one hears the attacker (0.0 before any such row)."""
        return self.rows_attacked / self.rows_with_victims if self.rows_with_victims else 0.0

    @property
    def action_flip_rate(self) -> float:
        """``victims_flipped / victims_seen``: fraction of victim decisions changed by the attack, over all steps with
        an attacker (un-attacked steps count as not flipped). NaN when flips were not tracked or no victim was seen."""
        if not self.flips_tracked or not self.victims_seen:
            return float("nan")
        return self.victims_flipped / self.victims_seen

    @property
    def action_flip_rate_when_attacked(self) -> float:
        """``victims_flipped / victims_in_attacked_rows``: flip rate restricted to attacked steps (NaN if none)."""
        if not self.flips_tracked or not self.victims_in_attacked_rows:
            return float("nan")
        return self.victims_flipped / self.victims_in_attacked_rows

    def as_dict(self) -> dict[str, Any]:
        """Counters plus the derived rates, as plain numbers (for loggers and JSON); ``flip_pairs`` as
        ``{"clean->sent": count}``."""
        out: dict[str, Any] = {k: float(v) for k, v in asdict(self).items() if k != "flip_pairs"}
        out["flip_pairs"] = {f"{a}->{b}": n for (a, b), n in sorted(self.flip_pairs.items())}
        out["fraction_attacked"] = self.fraction_attacked
        out["fraction_attacked_with_victims"] = self.fraction_attacked_with_victims
        out["action_flip_rate"] = self.action_flip_rate
        out["action_flip_rate_when_attacked"] = self.action_flip_rate_when_attacked
        return out

    def merge(self, other: AttackStats) -> None:
        """Add ``other``'s counters to this one (``last_*`` taken from ``other``)."""
        for name in (
            "calls", "rows_total", "rows_seen", "rows_with_victims", "rows_attacked", "victims_seen",
            "victims_in_attacked_rows", "rows_feasible", "rows_blocked_on_purpose",
        ):  # fmt: skip
            setattr(self, name, getattr(self, name) + getattr(other, name))
        self.victims_flipped += other.victims_flipped
        for pair, count in other.flip_pairs.items():
            self.flip_pairs[pair] = self.flip_pairs.get(pair, 0) + count
        self.last_rows_seen, self.last_rows_attacked = other.last_rows_seen, other.last_rows_attacked
        self.flips_tracked = self.flips_tracked or other.flips_tracked


def check_action_index(name: str, value: object) -> int | None:
    """``value`` as an optional action index: None, or an int >= 0 (a bool is not one).

    :raises ValueError: naming ``name`` and the value.
    """
    if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 0):
        raise ValueError(f"{name} must be None or an action index >= 0, got {name}={value!r}")
    return value


def victim_mask(attacker_mask: Tensor, comm_mask: Tensor) -> Tensor:
    """Victims: non-attackers that receive from at least one attacker.

    :param attacker_mask: ``(B, N)`` bool.
    :param comm_mask: ``(B, N, N)``, ``comm_mask[b, i, j] != 0`` when receiver ``i`` hears sender ``j``.
    :return: ``(B, N)`` bool, ``victims[b, i] = not attacker[b, i] and any_j(comm[b, i, j] and attacker[b, j])``.
    """
    att = attacker_mask.bool()
    hears_attacker = ((comm_mask != 0) & att[:, None, :]).any(dim=-1)
    return hears_attacker & ~att


def _check_inputs(messages: Tensor, attacker_mask: Tensor, comm_mask: Tensor) -> None:
    if messages.dim() != 3:
        raise ValueError(f"messages must be (B, N, D), got shape {tuple(messages.shape)}")
    b, n, _ = messages.shape
    if tuple(attacker_mask.shape) != (b, n):
        raise ValueError(f"attacker_mask must be (B, N) = {(b, n)}, got shape {tuple(attacker_mask.shape)}")
    if tuple(comm_mask.shape) != (b, n, n):
        raise ValueError(f"comm_mask must be (B, N, N) = {(b, n, n)}, got shape {tuple(comm_mask.shape)}")


class MessageAttack:
    """Base class of all message attacks.

    Subclasses implement :meth:`_attack`; :meth:`perturb` (the contract's entry point) validates shapes, skips the
    work when there is no attacker, applies the "only attacker rows change" rule, updates :attr:`stats` and
    optionally measures action flips.

    :param track_flips: measure the victims' argmax-action flip rate (costs two extra ``victim_logits_fn`` forwards
        per call for the noise attacks, one for PGD).
    :param seed: seed of the attack's own ``torch.Generator`` (random attacks only); ``None`` draws a fresh seed.

    Attributes:

    * ``stats`` (:class:`AttackStats`): counters since the last ``reset``;
    * ``recording`` (bool): when False, ``perturb`` still attacks but updates no statistics and measures no flips.
      :class:`~sb3_trustcomm.callbacks.AttackCallback` turns it off during ``train()`` so PPO's minibatch
      recomputation does not count as env steps.
    """

    #: registry name (set by subclasses)
    name: str = "base"
    #: :class:`~sb3_trustcomm.comm.view.CommView` fields the attack needs beyond the clean messages and logits (e.g.
    #: ``{"trust", "predicted"}``); attaching it to a policy without them raises ``MissingModuleError``
    requires: frozenset[str] = frozenset()
    #: the attack reads the policy's read-only view (``perturb(..., view=...)``)
    white_box: bool = False
    #: whether the attack's output depends on a random generator (documented PPO caveat: SB3 recomputes the
    #: forward in ``train()``, where a random attack draws *different* messages than during the rollout)
    stochastic: bool = False

    def __init__(self, track_flips: bool = True, seed: int | None = None) -> None:
        self.track_flips = bool(track_flips)
        self.recording = True
        self.stats = AttackStats()
        self._seed = seed
        self._generators: dict[torch.device, torch.Generator] = {}
        # (clean logits, sent logits) a subclass may leave here so flip tracking reuses its forwards
        self._flip_logits: tuple[Tensor | None, Tensor | None] = (None, None)
        self._view: CommView | None = None
        #: env slot of each batch row of the next :meth:`perturb` calls, set by the vectorised evaluation (which passes
        #: only the envs still playing); None: row ``b`` is env ``b`` (one env, or a VecEnv rollout)
        self.env_rows: list[int] | None = None

    # ------------------------------------------------------------------ public API
    def perturb(
        self,
        messages: Tensor,
        attacker_mask: Tensor,
        victim_logits_fn: VictimLogitsFn,
        comm_mask: Tensor,
        view: CommView | None = None,
    ) -> Tensor:
        """Return the messages actually sent.

        :param messages: ``(B, N, D)`` clean messages (in (-1, 1)).
        :param attacker_mask: ``(B, N)`` bool (or 0/1), true for adversarial senders.
        :param victim_logits_fn: ``messages (B, N, D) -> logits (B, N, A)`` through the real policy.
        :param comm_mask: ``(B, N, N)`` receiver x sender.
        :param view: the policy's read-only :class:`~sb3_trustcomm.comm.view.CommView` of this forward pass (the
            networks always pass it); needed by white-box attacks, ignored by the others.
        :return: ``(B, N, D)``; rows ``[b, j]`` with ``attacker_mask[b, j]`` false are exactly ``messages[b, j]``.
        :raises MissingModuleError: a white-box attack without a view, or with a view lacking :attr:`requires`.
        """
        _check_inputs(messages, attacker_mask, comm_mask)
        if self.white_box:
            if view is None:
                raise MissingModuleError(
                    f"attack {self.name!r} is white-box: perturb(...) needs the policy's view=CommView "
                    "(the communication policies pass it)"
                )
            view.require(self.requires, self.name)
        self._view = view
        att = attacker_mask.to(device=messages.device).bool()
        comm_mask = comm_mask.to(device=messages.device)
        row_has_attacker = att.any(dim=1)
        if self.recording:
            self.stats.calls += 1
            self.stats.rows_total += int(messages.shape[0])
            self.stats.last_rows_seen = int(row_has_attacker.sum())
            self.stats.rows_seen += self.stats.last_rows_seen
            self.stats.last_rows_attacked = 0
        if not bool(row_has_attacker.any()):
            self._view = None
            return messages
        self._flip_logits = (None, None)
        if self.recording:
            self.stats.rows_with_victims += int(victim_mask(att, comm_mask).any(dim=1).sum())
        sent, attacked_rows = self._attack(messages, att, victim_logits_fn, comm_mask)
        attacked_rows = attacked_rows & row_has_attacker
        # enforce the contract whatever the subclass did: non-attacker rows and un-attacked batch rows are clean
        keep = (~att) | (~attacked_rows[:, None])
        sent = torch.where(keep[..., None], messages, sent)
        if self.recording:
            n_att = int(attacked_rows.sum())
            self.stats.rows_attacked += n_att
            self.stats.last_rows_attacked = n_att
            if self.track_flips:
                clean_logits, sent_logits = self._flip_logits
                self._record_flips(messages, sent, att, attacked_rows, victim_logits_fn, comm_mask, clean_logits, sent_logits)
        self._flip_logits = (None, None)
        self._view = None
        return sent

    __call__ = perturb

    def reset(self, seed: int | None = None) -> None:
        """Clear statistics and internal state; reseed the generator (``seed`` or the constructor's seed)."""
        self.stats.reset()
        if seed is not None:
            self._seed = seed
        self._generators.clear()
        self.reset_episode()

    def reset_episode(self, env: int | None = None) -> None:
        """Hook called by the evaluation harness at each episode start (e.g. to clear a replay buffer).

        :param env: the env slot (see :attr:`env_rows`) whose episode starts; None: every env (sequential evaluation).
        """

    def params(self) -> dict[str, Any]:
        """Constructor parameters (JSON-able), for logs and results."""
        return {"track_flips": self.track_flips, "seed": self._seed}

    def spec(self) -> dict[str, Any]:
        """``{"name": ..., "params": {...}}``: enough to rebuild the attack with ``make_attack``."""
        return {"name": self.name, "params": self.params()}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params().items())
        return f"{type(self).__name__}({args})"

    # ------------------------------------------------------------------ for subclasses
    def _attack(
        self, messages: Tensor, attacker_mask: Tensor, victim_logits_fn: VictimLogitsFn, comm_mask: Tensor
    ) -> tuple[Tensor, Tensor]:
        """Return ``(candidate sent messages (B, N, D), attacked rows (B,) bool)``.

        Only ``candidate[b, j]`` for attackers ``j`` of attacked rows ``b`` is used; :meth:`perturb` restores the rest.
        A subclass that already evaluated ``victim_logits_fn`` on the clean (and/or final) messages may store them in
        ``self._flip_logits = (clean_logits, sent_logits)`` to spare the flip-tracking forwards.
        """
        raise NotImplementedError

    def generator(self, device: torch.device) -> torch.Generator:
        """The attack's own ``torch.Generator`` on ``device`` (created and seeded on first use)."""
        if device not in self._generators:
            g = torch.Generator(device=device)
            if self._seed is None:
                g.seed()
            else:
                g.manual_seed(int(self._seed))
            self._generators[device] = g
        return self._generators[device]

    def _record_flips(
        self,
        clean: Tensor,
        sent: Tensor,
        attacker_mask: Tensor,
        attacked_rows: Tensor,
        victim_logits_fn: VictimLogitsFn,
        comm_mask: Tensor,
        clean_logits: Tensor | None = None,
        sent_logits: Tensor | None = None,
    ) -> None:
        """Count victims whose argmax action differs between clean and sent messages (no gradients)."""
        victims = victim_mask(attacker_mask, comm_mask)
        with torch.no_grad():
            if clean_logits is None:
                clean_logits = victim_logits_fn(clean)
            if sent_logits is None:
                sent_logits = victim_logits_fn(sent) if bool(attacked_rows.any()) else clean_logits
            clean_actions, sent_actions = clean_logits.argmax(-1), sent_logits.argmax(-1)
            flipped = (clean_actions != sent_actions) & victims & attacked_rows[:, None]
            counted = victims & attacked_rows[:, None]
            n_actions = clean_logits.shape[-1]
            codes, counts = torch.unique(clean_actions[counted] * n_actions + sent_actions[counted], return_counts=True)
        for code, count in zip(codes.tolist(), counts.tolist(), strict=True):  # one entry per distinct pair
            pair = divmod(code, n_actions)
            self.stats.flip_pairs[pair] = self.stats.flip_pairs.get(pair, 0) + count
        self.stats.flips_tracked = True
        self.stats.victims_seen += int(victims.sum())
        self.stats.victims_in_attacked_rows += int((victims & attacked_rows[:, None]).sum())
        self.stats.victims_flipped += int(flipped.sum())


# ---------------------------------------------------------------------- attacker selection helpers
def attacker_mask_from_obs(obs: dict[str, Any] | Any, device: torch.device | str | None = None) -> Tensor:
    """``(B, N)`` bool attacker mask from an observation dict's ``attacker`` key (``(N,)`` or ``(B, N)``).

    :raises KeyError: when the observation has no ``attacker`` key.
    """
    if "attacker" not in obs:
        raise KeyError(f"observation has no 'attacker' key (keys: {sorted(obs.keys())})")
    value = obs["attacker"]
    t = value if isinstance(value, Tensor) else torch.as_tensor(np.asarray(value))
    if t.dim() == 1:
        t = t[None]
    return (t.to(device) if device is not None else t) > 0.5
