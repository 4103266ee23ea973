"""TrustCommA2C: A2C plus the communication policy's auxiliary losses (section IV.C of the paper).

Eq. 5 of the paper is an actor-critic loss; this is its closest SB3 form.
``L_tot = L_A2C + tom_coef * L_ToM (eq. 4) + trust_coef * L_trust + recon_coef * L_rec``. :meth:`TrustCommA2C.train`
is a copy of SB3 2.9.2's ``A2C.train`` whose only changes are marked ``# TrustComm:``. With all coefficients at 0 the
run is bit-identical to ``A2C`` with the same seed and hyper-parameters.
"""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import torch as th
from gymnasium import spaces
from stable_baselines3 import A2C
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import explained_variance
from torch.nn import functional as F

from sb3_trustcomm.a2c_trustcomm.policies import POLICY_ALIASES
from sb3_trustcomm.common.aux import AuxLossMixin

__all__ = ["TrustCommA2C"]

SelfTrustCommA2C = TypeVar("SelfTrustCommA2C", bound="TrustCommA2C")


class TrustCommA2C(AuxLossMixin, A2C):
    """A2C with the auxiliary losses of TrustCommNet.

    All A2C parameters keep their SB3 meaning (defaults: ``n_steps=16`` per env, ``gamma=0.97``, a little entropy
    bonus). ``tom_coef``, ``trust_coef``, ``recon_coef``: as in :class:`sb3_trustcomm.TrustCommPPO`. Load saved
    models with ``TrustCommA2C.load``.
    """

    algorithm_family: ClassVar[str] = "TrustCommA2C"

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {**A2C.policy_aliases, **POLICY_ALIASES}

    def __init__(
        self,
        policy: str | type[ActorCriticPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 7e-4,
        n_steps: int = 16,
        gamma: float = 0.97,
        gae_lambda: float = 1.0,
        ent_coef: float = 0.01,
        vf_coef: float = 0.5,
        max_grad_norm: float = 0.5,
        tom_coef: float = 1.0,
        trust_coef: float = 0.5,
        recon_coef: float = 0.5,
        rms_prop_eps: float = 1e-5,
        use_rms_prop: bool = True,
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        rollout_buffer_class: type[RolloutBuffer] | None = None,
        rollout_buffer_kwargs: dict[str, Any] | None = None,
        normalize_advantage: bool = False,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        # before super().__init__: A2C calls _setup_model there, which checks the policy against the coefficients
        self._init_aux(tom_coef, trust_coef, recon_coef)
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            n_steps=n_steps,
            gamma=gamma,
            gae_lambda=gae_lambda,
            ent_coef=ent_coef,
            vf_coef=vf_coef,
            max_grad_norm=max_grad_norm,
            rms_prop_eps=rms_prop_eps,
            use_rms_prop=use_rms_prop,
            use_sde=use_sde,
            sde_sample_freq=sde_sample_freq,
            rollout_buffer_class=rollout_buffer_class,
            rollout_buffer_kwargs=rollout_buffer_kwargs,
            normalize_advantage=normalize_advantage,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=_init_setup_model,
        )

    def _setup_model(self) -> None:
        self._check_schedules()  # before SB3 builds the optimizer from them
        super()._setup_model()
        self._check_setup()

    def train(self) -> None:
        """Update policy using the gathered rollout buffer, one gradient step (copy of SB3 2.9.2 ``A2C.train``)."""
        # Switch to train mode (this affects batch norm / dropout)
        self.policy.set_training_mode(True)

        # Update optimizer learning rate
        self._update_learning_rate(self.policy.optimizer)

        aux_logs: dict[str, list[float]] = {}  # TrustComm: unweighted aux terms
        # This will only loop once (get all data in one go)
        for rollout_data in self.rollout_buffer.get(batch_size=None):
            actions = rollout_data.actions
            if isinstance(self.action_space, spaces.Discrete):
                # Convert discrete action from float to long
                actions = actions.long().flatten()

            # TrustComm: one forward for the actor-critic outputs and the active auxiliary terms
            values, log_prob, entropy, aux_loss, aux_values = self._evaluate_actions(rollout_data.observations, actions)
            for name, value in aux_values.items():
                aux_logs.setdefault(name, []).append(value)
            values = values.flatten()

            # Normalize advantage (not present in the original implementation)
            advantages = rollout_data.advantages
            if self.normalize_advantage:
                advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)

            # Policy gradient loss
            policy_loss = -(advantages * log_prob).mean()

            # Value loss using the TD(gae_lambda) target
            value_loss = F.mse_loss(rollout_data.returns, values)

            # Entropy loss favor exploration
            if entropy is None:
                # Approximate entropy when no analytical form
                entropy_loss = -th.mean(-log_prob)
            else:
                entropy_loss = -th.mean(entropy)

            loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
            if aux_loss is not None:  # TrustComm: absent (not 0 * term) when every coefficient is 0
                loss = loss + aux_loss

            # Optimization step
            self.policy.optimizer.zero_grad()
            loss.backward()

            # Clip grad norm
            th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()

        explained_var = explained_variance(self.rollout_buffer.values.flatten(), self.rollout_buffer.returns.flatten())

        self._n_updates += 1
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/explained_variance", explained_var)
        self.logger.record("train/entropy_loss", entropy_loss.item())
        self.logger.record("train/policy_loss", policy_loss.item())
        self.logger.record("train/value_loss", value_loss.item())
        if hasattr(self.policy, "log_std"):
            self.logger.record("train/std", th.exp(self.policy.log_std).mean().item())
        self._record_aux(aux_logs)  # TrustComm

    def learn(
        self: SelfTrustCommA2C,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 100,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfTrustCommA2C:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name or self.default_tb_log_name(),
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
