"""TrustCommPPO: PPO plus the communication policy's auxiliary losses (section IV.C of the paper).

``L_tot = L_PPO + tom_coef * L_ToM (eq. 4) + trust_coef * L_trust + recon_coef * L_rec``. A thin subclass of SB3's
PPO in the sb3-contrib way: :meth:`TrustCommPPO.train` is a copy of SB3 2.9.2's ``PPO.train`` whose only changes
are marked ``# TrustComm:`` (re-diff it on every SB3 upgrade). With all coefficients at 0 the run is bit-identical
to ``PPO`` with the same seed and hyper-parameters.
"""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import DictRolloutBuffer, RolloutBuffer
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import explained_variance
from torch.nn import functional as F

from sb3_trustcomm.common.aux import AuxLossMixin
from sb3_trustcomm.common.sent_cache import ReplaySentMessages, SentMessageRolloutBuffer
from sb3_trustcomm.ppo_trustcomm.policies import POLICY_ALIASES

__all__ = ["TrustCommPPO"]

SelfTrustCommPPO = TypeVar("SelfTrustCommPPO", bound="TrustCommPPO")


class TrustCommPPO(AuxLossMixin, PPO):
    """PPO with the auxiliary losses of TrustCommNet.

    All PPO parameters keep their SB3 meaning; the defaults are tuned for short multi-agent runs (smaller rollouts
    and minibatches, ``gamma=0.97`` for episodes of tens of steps, a little entropy bonus for the 7^N joint
    action). Additional parameters:

    :param tom_coef: weight of the ToM KL loss (eq. 4, ``"tom_kl"``); the paper's ``L_tot = L_ToM + L_AC`` is 1.0
    :param trust_coef: weight of TrustNet's self-supervised detection loss (``"trust_bce"``): BCE of the trust
        ``eta_j`` against "not corrupted" on messages corrupted on the fly by random perturbations
        (:class:`sb3_trustcomm.comm.corruption.MessageCorruption`), never by the attacker (zero-shot claim)
    :param recon_coef: weight of the reconstruction loss of eq. 3 (``"recon_mse"``)
    :param reuse_attack_messages: keep the messages the rollout actually sent under an attack and reuse them in
        ``train()`` instead of re-running the attack on every minibatch (:mod:`sb3_trustcomm.common.sent_cache`):
        PGD-on training costs about what clean training does, and the first minibatch's PPO ratio is exactly 1 for
        every attack. Off by default (the runs in RESULTS.md re-ran the attack); no effect on clean rollouts.

    A term is requested from the policy only when its coefficient is ``> 0``. Policy names usable as strings:
    ``"TrustCommPolicy"``, ``"MagicPolicy"``, ``"IC3NetPolicy"``, ``"NoCommPolicy"`` (and SB3's own).
    Load saved models with ``TrustCommPPO.load``: ``PPO.load`` would load them but train without the aux losses.
    """

    algorithm_family: ClassVar[str] = "TrustCommPPO"

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {**PPO.policy_aliases, **POLICY_ALIASES}

    def __init__(
        self,
        policy: str | type[ActorCriticPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 3e-4,
        n_steps: int = 256,
        batch_size: int = 64,
        n_epochs: int = 10,
        gamma: float = 0.97,
        gae_lambda: float = 0.95,
        clip_range: float | Schedule = 0.2,
        clip_range_vf: float | Schedule | None = None,
        normalize_advantage: bool = True,
        ent_coef: float = 0.01,
        vf_coef: float = 0.5,
        max_grad_norm: float = 0.5,
        tom_coef: float = 1.0,
        trust_coef: float = 0.5,
        recon_coef: float = 0.5,
        reuse_attack_messages: bool = False,
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        rollout_buffer_class: type[RolloutBuffer] | None = None,
        rollout_buffer_kwargs: dict[str, Any] | None = None,
        target_kl: float | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        # before super().__init__: PPO calls _setup_model there, which checks the policy against the coefficients
        self._init_aux(tom_coef, trust_coef, recon_coef)
        self.reuse_attack_messages = bool(reuse_attack_messages)
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            n_steps=n_steps,
            batch_size=batch_size,
            n_epochs=n_epochs,
            gamma=gamma,
            gae_lambda=gae_lambda,
            clip_range=clip_range,
            clip_range_vf=clip_range_vf,
            normalize_advantage=normalize_advantage,
            ent_coef=ent_coef,
            vf_coef=vf_coef,
            max_grad_norm=max_grad_norm,
            use_sde=use_sde,
            sde_sample_freq=sde_sample_freq,
            rollout_buffer_class=rollout_buffer_class,
            rollout_buffer_kwargs=rollout_buffer_kwargs,
            target_kl=target_kl,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=_init_setup_model,
        )

    def _setup_model(self) -> None:
        custom_buffer = self.rollout_buffer_class not in (None, DictRolloutBuffer)  # SB3 fills in the default
        self._check_schedules()  # before SB3 builds the optimizer from them
        super()._setup_model()
        self._check_setup()
        if getattr(self, "reuse_attack_messages", False):
            if not isinstance(self.observation_space, spaces.Dict) or custom_buffer:
                raise ValueError(
                    "reuse_attack_messages needs the Dict observation of a communication env and SB3's default "
                    f"rollout buffer (got observation space {type(self.observation_space).__name__}, "
                    f"rollout_buffer_class={self.rollout_buffer_class})"
                )
            self.rollout_buffer = SentMessageRolloutBuffer(
                self.n_steps,
                self.observation_space,  # type: ignore[arg-type]
                self.action_space,
                device=self.device,
                gamma=self.gamma,
                gae_lambda=self.gae_lambda,
                n_envs=self.n_envs,
                sent_source=lambda: getattr(self.policy, "rollout_sent", None),
                **(self.rollout_buffer_kwargs or {}),
            )

    def train(self) -> None:
        """Update the policy from the rollout buffer; with ``reuse_attack_messages`` the policy's attack is replaced
        by the rollout's stored messages for the duration (restored afterwards, also on error)."""
        buffer = self.rollout_buffer
        if not (isinstance(buffer, SentMessageRolloutBuffer) and buffer.has_sent):
            self._train(None)
            return
        attack, replay = self.policy.attack, ReplaySentMessages()  # type: ignore[union-attr]
        self.policy.set_attack(replay)  # type: ignore[operator]
        try:
            self._train(replay)
        finally:
            self.policy.set_attack(attack)  # type: ignore[operator]

    def _train(self, replay: ReplaySentMessages | None) -> None:  # noqa: C901 (a copy of SB3 PPO.train, kept diffable)
        """Update policy using the currently gathered rollout buffer (copy of SB3 2.9.2 ``PPO.train``)."""
        # Switch to train mode (this affects batch norm / dropout)
        self.policy.set_training_mode(True)
        # Update optimizer learning rate
        self._update_learning_rate(self.policy.optimizer)
        # Compute current clip range
        clip_range = self.clip_range(self._current_progress_remaining)  # type: ignore[operator]
        # Optional: clip range for the value function
        if self.clip_range_vf is not None:
            clip_range_vf = self.clip_range_vf(self._current_progress_remaining)  # type: ignore[operator]

        entropy_losses = []
        pg_losses, value_losses = [], []
        clip_fractions = []
        aux_logs: dict[str, list[float]] = {}  # TrustComm: unweighted aux terms per minibatch
        first_ratio_max_dev: float | None = None  # TrustComm: max |ratio - 1| of the first minibatch

        continue_training = True
        # train for n_epochs epochs
        for epoch in range(self.n_epochs):
            approx_kl_divs = []
            # Do a complete pass on the rollout buffer
            for rollout_data in self.rollout_buffer.get(self.batch_size):
                actions = rollout_data.actions
                if isinstance(self.action_space, spaces.Discrete):
                    # Convert discrete action from float to long
                    actions = rollout_data.actions.long().flatten()

                if replay is not None:  # TrustComm: this minibatch's messages as sent in the rollout
                    replay.load(rollout_data.sent_messages, rollout_data.sent_valid)
                # TrustComm: one forward for the actor-critic outputs and the active auxiliary terms
                values, log_prob, entropy, aux_loss, aux_values = self._evaluate_actions(rollout_data.observations, actions)
                for name, value in aux_values.items():
                    aux_logs.setdefault(name, []).append(value)
                values = values.flatten()
                # Normalize advantage
                advantages = rollout_data.advantages
                # Normalization does not make sense if mini batchsize == 1, see GH issue #325
                if self.normalize_advantage and len(advantages) > 1:
                    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)

                # ratio between old and new policy, should be one at the first iteration
                ratio = th.exp(log_prob - rollout_data.old_log_prob)
                if first_ratio_max_dev is None:  # TrustComm: proves the rollout-time forward was deterministic
                    first_ratio_max_dev = float(th.abs(ratio.detach() - 1).max())

                # clipped surrogate loss
                policy_loss_1 = advantages * ratio
                policy_loss_2 = advantages * th.clamp(ratio, 1 - clip_range, 1 + clip_range)
                policy_loss = -th.min(policy_loss_1, policy_loss_2).mean()

                # Logging
                pg_losses.append(policy_loss.item())
                clip_fraction = th.mean((th.abs(ratio - 1) > clip_range).float()).item()
                clip_fractions.append(clip_fraction)

                if self.clip_range_vf is None:
                    # No clipping
                    values_pred = values
                else:
                    # Clip the difference between old and new value
                    # NOTE: this depends on the reward scaling
                    values_pred = rollout_data.old_values + th.clamp(
                        values - rollout_data.old_values, -clip_range_vf, clip_range_vf
                    )
                # Value loss using the TD(gae_lambda) target
                value_loss = F.mse_loss(rollout_data.returns, values_pred)
                value_losses.append(value_loss.item())

                # Entropy loss favor exploration
                if entropy is None:
                    # Approximate entropy when no analytical form
                    entropy_loss = -th.mean(-log_prob)
                else:
                    entropy_loss = -th.mean(entropy)

                entropy_losses.append(entropy_loss.item())

                loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
                if aux_loss is not None:  # TrustComm: absent (not 0 * term) when every coefficient is 0
                    loss = loss + aux_loss

                # Calculate approximate form of reverse KL Divergence for early stopping
                # see issue #417: https://github.com/DLR-RM/stable-baselines3/issues/417
                # and discussion in PR #419: https://github.com/DLR-RM/stable-baselines3/pull/419
                # and Schulman blog: http://joschu.net/blog/kl-approx.html
                with th.no_grad():
                    log_ratio = log_prob - rollout_data.old_log_prob
                    approx_kl_div = th.mean((th.exp(log_ratio) - 1) - log_ratio).cpu().numpy()
                    approx_kl_divs.append(approx_kl_div)

                if self.target_kl is not None and approx_kl_div > 1.5 * self.target_kl:
                    continue_training = False
                    if self.verbose >= 1:
                        print(f"Early stopping at step {epoch} due to reaching max kl: {approx_kl_div:.2f}")
                    break

                # Optimization step
                self.policy.optimizer.zero_grad()
                loss.backward()
                # Clip grad norm
                th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                self.policy.optimizer.step()

            self._n_updates += 1
            if not continue_training:
                break

        explained_var = explained_variance(self.rollout_buffer.values.flatten(), self.rollout_buffer.returns.flatten())

        # Logs
        self.logger.record("train/entropy_loss", np.mean(entropy_losses))
        self.logger.record("train/policy_gradient_loss", np.mean(pg_losses))
        self.logger.record("train/value_loss", np.mean(value_losses))
        self.logger.record("train/approx_kl", np.mean(approx_kl_divs))
        self.logger.record("train/clip_fraction", np.mean(clip_fractions))
        self.logger.record("train/loss", loss.item())
        self.logger.record("train/explained_variance", explained_var)
        if hasattr(self.policy, "log_std"):
            self.logger.record("train/std", th.exp(self.policy.log_std).mean().item())

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/clip_range", clip_range)
        if self.clip_range_vf is not None:
            self.logger.record("train/clip_range_vf", clip_range_vf)
        # TrustComm: auxiliary terms and the first-minibatch ratio check
        self._record_aux(aux_logs)
        if first_ratio_max_dev is not None:
            self.first_ratio_max_dev = first_ratio_max_dev
            self.logger.record("train/first_ratio_max_dev", first_ratio_max_dev)

    def learn(
        self: SelfTrustCommPPO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfTrustCommPPO:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name or self.default_tb_log_name(),
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
