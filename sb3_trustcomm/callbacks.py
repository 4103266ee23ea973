"""SB3 callbacks: switch a message attack on at a rollout boundary, and log communication statistics.

``AttackCallback`` (paper protocol: pretrain clean, then expose the team to the attacker)::

    model = TrustCommPPO("TrustCommPolicy", env, n_steps=100, ...)        # 4 envs x 100 steps = 400 per rollout
    model.learn(200_000, callback=AttackCallback(make_attack("pgd"), start_timestep=4000))

``CommMetricsCallback`` logs ``policy.last_stats`` as ``comm/<key>``; our algorithms add one themselves, plain SB3
algorithms need it passed (``PPO(TrustCommPolicy, env).learn(n, callback=CommMetricsCallback())``).

Why at a rollout boundary: SB3 collects a rollout under ``no_grad`` and recomputes every log-prob in ``train()``
with the policy *as it is then*. If the attack flips on mid-rollout, the first part of the rollout was collected
clean but is recomputed attacked, so PPO's ratio is wrong for the whole rollout. Switching in
``_on_rollout_start`` keeps every rollout entirely clean or entirely attacked.

Save / load: the attack is a plain attribute of the policy (``policy.set_attack``), **not** part of the
``state_dict``. A model saved after the switch therefore **reloads with the attack OFF**; re-attach it with
``model.policy.set_attack(attack)`` or keep the callback in the resumed ``learn`` call (it switches on again in
``_on_training_start`` when ``model.num_timesteps >= start_timestep``).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from sb3_trustcomm.attacks.base import AttackStats, MessageAttack
from sb3_trustcomm.attacks.registry import AttackLike, resolve_attack
from sb3_trustcomm.common.aux import CommMetricsCallback

__all__ = ["AttackCallback", "CommMetricsCallback"]


class AttackCallback(BaseCallback):
    """Attach ``attack`` to ``model.policy`` at the first rollout boundary with ``model.num_timesteps >= start``.

    The callback owns the policy's attack slot for the run: before the switch it keeps the policy clean
    (``set_attack(None)``), after it keeps ``attack`` attached.

    Logged at the end of every rollout (so values land in the dump that follows the rollout):

    * ``attack/enabled``: 1 if the rollout was collected under attack, else 0;
    * ``attack/rate``: fraction of steps with an attacker on which the attack acted (``AttackStats``; PGD's
      ``beta`` rule of eq. 2 makes it < 1); 0 while off;
    * ``attack/rate_with_victims``: the same over steps where someone hears an attacker (isolates the ``beta`` rule);
    * ``attack/action_flip_rate``: fraction of victim decisions whose greedy action under the sent messages differs
      from the one under the clean messages (the attack's own clean-vs-attacked forward; needs ``track_flips``);
    * ``attack/success_rate``: share of episodes finished in this rollout with ``info["is_success"]`` (absent if none
      finished) -- unlike ``rollout/success_rate`` it never mixes clean and attacked episodes;
    * ``attack/switched_at``: the ``num_timesteps`` of the switch (once on).

    Statistics cover exactly the rollout's env steps: they are reset at rollout start, read as they were after the
    last env step (SB3's extra bootstrap-value forward at rollout end is not counted), and ``attack.recording`` is
    switched off at rollout end so that PPO's minibatch recomputation in ``train()`` does not count either.

    :param attack: the attack (or any spec accepted by ``resolve_attack``: name, ``(name, params)``, mapping).
    :param start_timestep: switch on once ``model.num_timesteps >= start_timestep`` (use ``>=``: it grows by
        ``n_envs`` per step; choose ``n_steps * n_envs`` dividing it to switch at exactly that step).
    :param at_rollout_boundary: True (default) switches in ``_on_rollout_start`` only; False also checks in
        ``_on_step`` (mid-rollout switch, for ablations only: it corrupts the straddling rollout's PPO ratio).
    :param verbose: 1 prints the switch.
    """

    def __init__(
        self,
        attack: AttackLike,
        start_timestep: int = 4000,
        at_rollout_boundary: bool = True,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose=verbose)
        resolved = resolve_attack(attack)
        if resolved is None:
            raise ValueError(f"AttackCallback needs an attack, got attack={attack!r}")
        if isinstance(start_timestep, bool) or int(start_timestep) != start_timestep or start_timestep < 0:
            raise ValueError(f"start_timestep must be an int >= 0, got start_timestep={start_timestep!r}")
        self.attack: MessageAttack = resolved
        self.start_timestep = int(start_timestep)
        self.at_rollout_boundary = bool(at_rollout_boundary)
        self.enabled = False
        self.switched_at: int | None = None
        self._episode_successes: list[bool] = []
        #: the attack's statistics over the current / last rollout's env steps
        self.rollout_stats = AttackStats()

    # -- switching -------------------------------------------------------------------------------------------------
    def _init_callback(self) -> None:
        if not callable(getattr(self.model.policy, "set_attack", None)):
            raise TypeError(
                f"{type(self.model.policy).__name__} has no set_attack(...); AttackCallback needs a communication policy "
                "(TrustCommPolicy, MagicPolicy, IC3NetPolicy, NoCommPolicy)"
            )

    def _maybe_switch(self) -> None:
        if self.enabled or self.model.num_timesteps < self.start_timestep:
            return
        self.model.policy.set_attack(self.attack)
        self.enabled = True
        if self.switched_at is None:  # keep the first switch step across resumed learn() calls
            self.switched_at = int(self.model.num_timesteps)
        self.attack.stats.reset()
        self.attack.recording = True
        if self.verbose:
            print(f"AttackCallback: attack {self.attack!r} on at num_timesteps={self.switched_at}")

    def _on_training_start(self) -> None:
        # a fresh or reloaded model: the policy starts clean (the attack is never saved); resumed runs past the start
        # step switch on here, before their first rollout
        self.enabled = False
        self.model.policy.set_attack(None)
        self._maybe_switch()

    def _on_rollout_start(self) -> None:
        self._maybe_switch()
        self._episode_successes = []
        self.attack.stats.reset()
        self.rollout_stats = AttackStats()
        self.attack.recording = True

    def _on_step(self) -> bool:
        if not self.at_rollout_boundary:
            self._maybe_switch()
        infos: Sequence[dict[str, Any]] = self.locals.get("infos", ()) or ()
        dones = self.locals.get("dones")
        for i, info in enumerate(infos):
            done = bool(dones[i]) if dones is not None and i < len(dones) else "episode" in info
            if done and "is_success" in info:
                self._episode_successes.append(bool(info["is_success"]))
        # snapshot after each env step: the bootstrap-value forward SB3 runs after the last step is not an env step
        self.rollout_stats = copy.copy(self.attack.stats)
        return True

    def _on_rollout_end(self) -> None:
        self.logger.record("attack/enabled", float(self.enabled))
        if self.enabled:
            stats = self.rollout_stats
            self.logger.record("attack/rate", stats.fraction_attacked)
            self.logger.record("attack/rate_with_victims", stats.fraction_attacked_with_victims)
            flip = stats.action_flip_rate
            if not math.isnan(flip):
                self.logger.record("attack/action_flip_rate", flip)
            self.logger.record("attack/switched_at", float(self.switched_at or 0))
        else:
            self.logger.record("attack/rate", 0.0)
        if self._episode_successes:
            self.logger.record("attack/success_rate", float(np.mean(self._episode_successes)))
        self.attack.recording = False  # train() recomputes the forward: not env steps

    def _on_training_end(self) -> None:
        self.attack.recording = True
