"""SB3 actor-critic policies over the communication networks: TrustComm, MAGIC, IC3Net, no-comm.

:class:`CommActorCriticPolicy` is an ``ActorCriticPolicy`` on the wrapper's Dict observation and
``MultiDiscrete([A] * N)`` joint action (agent-major). The whole communication pipeline
(:mod:`sb3_trustcomm.policies.networks`) sits in SB3's ``mlp_extractor`` slot, so it is built before the optimizer
and initialised with SB3's orthogonal scheme. A per-agent action head shared by all agents maps the actor latent
``(B, N, L)`` to logits ``(B, N, A)``, flattened to ``(B, N * A)`` for SB3's ``MultiCategoricalDistribution``; the
value head reads the centralised critic latent ``(B, Lv)``. ``forward``, ``evaluate_actions``,
``get_distribution`` and ``predict_values`` run the pipeline once per call.

Determinism: nothing outside the action distribution is random in the forward pass (the scheduler's Gumbel noise
is a hash of the observation, see :mod:`sb3_trustcomm.comm.scheduler`), so SB3's rollout pass (eval mode,
``no_grad``) and ``train()`` agree and the first PPO ratio is 1.

Hyper-parameters are JSON-able keyword arguments (``policy_kwargs``): the fields of the network's frozen config
dataclass (``network_class.config_class``, :mod:`sb3_trustcomm.policies.configs`), validated there. An attack is
attached with :meth:`CommActorCriticPolicy.set_attack`; it is a plain attribute, not part of the state_dict, so a
saved model always reloads clean.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable
from typing import Any, ClassVar

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.distributions import Distribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.preprocessing import preprocess_obs
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import Tensor, nn

from sb3_trustcomm.comm.view import CommView, MissingModuleError
from sb3_trustcomm.policies.ame import AMENetwork
from sb3_trustcomm.policies.configs import from_sb3_kwargs
from sb3_trustcomm.policies.networks import (
    AUX_TERMS,
    CommNetwork,
    CommObs,
    CommOutput,
    Encoded,
    IC3NetNetwork,
    MagicNetwork,
    MessageAttackLike,
    NoCommNetwork,
    TrustCommNetwork,
    comm_stats,
)
from sb3_trustcomm.policies.robust import TrustCommRobustNetwork, sender_ablation_actions

__all__ = [
    "ACTING_OPTIONS",
    "REQUIRED_OBS_KEYS",
    "AMEPolicy",
    "CommActorCriticPolicy",
    "IC3NetPolicy",
    "MagicPolicy",
    "NoCommPolicy",
    "PerAgentActionHead",
    "TrustCommPolicy",
    "TrustCommRobustPolicy",
]

REQUIRED_OBS_KEYS = ("obs", "pose", "pose_history", "comm_mask", "alive", "attacker")


class DictObsPassthrough(BaseFeaturesExtractor):
    """Placeholder features extractor: returns the preprocessed Dict unchanged (the network parses it)."""

    def __init__(self, observation_space: spaces.Dict) -> None:
        super().__init__(observation_space, features_dim=1)

    def forward(self, observations: dict[str, Tensor]) -> dict[str, Tensor]:  # type: ignore[override]
        return observations


class PerAgentActionHead(nn.Module):
    """Shared action head: ``(B, N, L) -> (B, N, A)``, flattened to ``(B, N * A)`` (agent-major) in ``forward``."""

    def __init__(self, latent_dim: int, n_actions: int) -> None:
        super().__init__()
        self.linear = nn.Linear(latent_dim, n_actions)

    def per_agent(self, latent: Tensor) -> Tensor:
        """:param latent: ``(B, N, L)``; :return: logits ``(B, N, A)``"""
        return self.linear(latent)

    def forward(self, latent: Tensor) -> Tensor:
        """:param latent: ``(B, N, L)``; :return: logits ``(B, N * A)``"""
        return self.linear(latent).flatten(start_dim=1)


def _check_spaces(observation_space: spaces.Space, action_space: spaces.Space) -> tuple[int, int, int, int, int]:
    """Validate the Dict observation / MultiDiscrete action contract. :return: (N, obs_dim, P, Hist, A)."""
    if not isinstance(observation_space, spaces.Dict):
        raise ValueError(f"communication policies need a Dict observation space, got {observation_space}")
    missing = [k for k in REQUIRED_OBS_KEYS if k not in observation_space.spaces]
    if missing:
        raise ValueError(
            f"observation space is missing key(s) {missing}; required keys: {list(REQUIRED_OBS_KEYS)} "
            "(see docs/ARCHITECTURE.md, observation contract)"
        )
    shapes = {k: tuple(observation_space[k].shape or ()) for k in REQUIRED_OBS_KEYS}
    if len(shapes["obs"]) != 2:
        raise ValueError(f"observation 'obs' must have shape (N, obs_dim), got {shapes['obs']}")
    n, obs_dim = shapes["obs"]
    pose_dim = shapes["pose"][-1] if len(shapes["pose"]) == 2 else -1
    hist = shapes["pose_history"][1] if len(shapes["pose_history"]) == 3 else -1
    expected = {
        "pose": (n, pose_dim),
        "pose_history": (n, hist, pose_dim),
        "comm_mask": (n, n),
        "alive": (n,),
        "attacker": (n,),
    }
    for key, shape in expected.items():
        if shapes[key] != shape or min(shape) <= 0:
            raise ValueError(f"observation {key!r} has shape {shapes[key]}, expected {shape} for N={n}")
    if not isinstance(action_space, spaces.MultiDiscrete) or action_space.nvec.ndim != 1:
        raise ValueError(f"communication policies need a 1-D MultiDiscrete([A] * N) action space, got {action_space}")
    nvec = action_space.nvec
    if len(nvec) != n or not np.all(nvec == nvec[0]):
        raise ValueError(f"action space must be MultiDiscrete([A] * {n}) (one slot per agent), got nvec={nvec.tolist()}")
    return n, obs_dim, pose_dim, hist, int(nvec[0])


ACTING_OPTIONS = ("eta_trust", "tom_radius", "sender_ablation")
"""Network options that change how a trained policy acts, not what it learned: settable on a loaded model
(:meth:`CommActorCriticPolicy.set_acting_options`)."""


class CommActorCriticPolicy(ActorCriticPolicy):
    """Actor-critic policy whose feature pipeline is a :class:`CommNetwork` (chosen by ``network_class``).

    :param observation_space: Dict space of the observation contract
    :param action_space: ``MultiDiscrete([A] * N)``
    :param lr_schedule: learning-rate schedule
    :param ortho_init: SB3's orthogonal initialisation (gains sqrt(2) / 0.01 actor / 1 critic)
    :param use_sde: must be False (passed by SB3's on-policy algorithms)
    :param optimizer_class: optimizer class
    :param optimizer_kwargs: optimizer keyword arguments
    :param normalize_images: unused (no images), kept for SB3 compatibility
    :param comm_config: network hyper-parameters, the fields of ``network_class.config_class`` (JSON-able)
    """

    network_class: ClassVar[type[CommNetwork]] = CommNetwork
    mlp_extractor: CommNetwork
    action_net: PerAgentActionHead

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.MultiDiscrete,
        lr_schedule: Schedule,
        ortho_init: bool = True,
        use_sde: bool = False,
        optimizer_class: type[torch.optim.Optimizer] = torch.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        **comm_config: Any,
    ) -> None:
        if self.network_class is CommNetwork:
            raise TypeError(
                "CommActorCriticPolicy is abstract: use TrustCommPolicy, MagicPolicy, IC3NetPolicy or NoCommPolicy"
            )
        if use_sde:
            raise ValueError(f"{type(self).__name__} has a discrete action space: use_sde must be False")
        self.n_agents, self.obs_dim, self.pose_dim, self.history, self.n_actions = _check_spaces(
            observation_space, action_space
        )
        comm_config = from_sb3_kwargs(comm_config)  # SB3's activation_fn / net_arch, where they mean our fields
        self._net_config = self.network_class.config_class.from_kwargs(comm_config)  # validated before super() builds
        self.last_stats: dict[str, float] = {}
        #: when True, every forward pass also fills :attr:`last_stats_rows` (one :func:`comm_stats` dict per batch row);
        #: the vectorised evaluation (``evaluate(..., n_envs > 1)``) turns it on for its duration
        self.record_row_stats = False
        self.last_stats_rows: list[dict[str, float]] | None = None
        self.rollout_sent: Tensor | None = None  # (B, N, D) sent by the last forward() under an attack
        self.last_comm: dict[str, Tensor] = {}
        #: set by TrustCommPPO / TrustCommA2C (AuxLossMixin); a plain SB3 trainer leaves it False and gets a warning
        self.aux_trainer = False
        self._warned_plain_trainer = False
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            ortho_init=ortho_init,
            features_extractor_class=DictObsPassthrough,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            normalize_images=normalize_images,
        )

    # -- construction ---------------------------------------------------------------------------------------------
    def _build(self, lr_schedule: Schedule) -> None:
        """Build network and heads, initialise, then the optimizer (so it sees every parameter)."""
        self.mlp_extractor = self.network_class(self.n_agents, self.obs_dim, self.pose_dim, **self._net_config.to_dict())
        self.action_net = PerAgentActionHead(self.mlp_extractor.latent_dim_pi, self.n_actions)
        self.value_net = nn.Linear(self.mlp_extractor.latent_dim_vf, 1)
        if self.ortho_init:
            for module, gain in ((self.mlp_extractor, np.sqrt(2)), (self.action_net, 0.01), (self.value_net, 1.0)):
                module.apply(lambda m, g=gain: self.init_weights(m, gain=g))
            self.mlp_extractor.reset_special_parameters()
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        for key in (
            "net_arch",
            "activation_fn",
            "log_std_init",
            "squash_output",
            "full_std",
            "use_expln",
            "features_extractor_class",
            "features_extractor_kwargs",
        ):
            data.pop(key, None)
        data.update(self.comm_config)
        return data

    @property
    def comm_config(self) -> dict[str, Any]:
        """The network's hyper-parameters, ``{field: value}`` (current: ``eta_trust`` follows its setter)."""
        return self.mlp_extractor.config.to_dict()

    def set_acting_options(self, **options: Any) -> None:
        """Change how the policy acts without touching a parameter: any of :data:`ACTING_OPTIONS` its network has
        (``eta_trust``, ``tom_radius``, ``sender_ablation``), validated by the network's config dataclass. What
        ``trustcomm evaluate --policy-option KEY=VALUE`` calls; saved with the model if it is saved afterwards.

        :raises ValueError: a key that is not an acting option, one this policy's network does not have, or a value
            its config refuses (the message names the key); nothing is changed then.
        """
        net = self.mlp_extractor
        fields = net.config.to_dict()
        for key in options:
            if key not in ACTING_OPTIONS:
                raise ValueError(f"{key!r} is not an acting option; expected one of {list(ACTING_OPTIONS)}")
            if key not in fields:
                have = [k for k in ACTING_OPTIONS if k in fields]
                raise ValueError(f"{type(self).__name__} has no option {key!r}; its acting options: {have}")
        net.config = type(net.config).from_kwargs({**fields, **options})

    # -- attack ---------------------------------------------------------------------------------------------------
    @property
    def attack(self) -> MessageAttackLike | None:
        """The attached message attack, or None."""
        return self.mlp_extractor.attack

    def set_attack(self, attack: MessageAttackLike | None) -> None:
        """Attach an attack (``perturb(messages, attacker_mask, victim_logits_fn, comm_mask)``) or detach with None.
        Not saved with the model. A policy without messages (NoComm) ignores it.

        :raises MissingModuleError: the attack needs modules (``attack.requires``) this policy lacks, e.g.
            ``adaptive_pgd`` on MAGIC (no TrustNet); the message names the attack and the policy.
        """
        try:
            self.mlp_extractor.set_attack(attack)
        except MissingModuleError as e:
            raise MissingModuleError(f"{type(self).__name__}: {e}") from None

    def comm_view(self, obs: PyTorchObs) -> CommView:
        """Read-only white-box :class:`~sb3_trustcomm.comm.view.CommView` of the clean forward pass on ``obs``
        (clean messages, ``victim_logits(messages, gate)``, and for TrustComm the ToM prediction, trust score and
        ``eta_trust``). For adaptive attacks and analysis; it changes nothing in the policy."""
        net = self.mlp_extractor
        if not net.uses_messages:
            raise ValueError(f"{type(self).__name__} sends no messages: it has no communication view")
        cobs = self.comm_obs(obs)
        return net.view(cobs, net.encode(cobs), self.action_net.per_agent)

    # -- the single pass ------------------------------------------------------------------------------------------
    def comm_obs(self, obs: PyTorchObs) -> CommObs:
        """Preprocess SB3's observation dict into :class:`CommObs`."""
        if not isinstance(obs, dict):
            raise ValueError(f"{type(self).__name__} expects a dict observation, got {type(obs).__name__}")
        return CommObs.from_dict(preprocess_obs(obs, self.observation_space))  # type: ignore[arg-type]

    def comm_forward(self, obs: PyTorchObs) -> CommOutput:
        """Run the communication pipeline once; refreshes :attr:`last_stats` and :attr:`last_comm`."""
        out = self.mlp_extractor(self.comm_obs(obs), self.action_net.per_agent)
        self.last_stats = comm_stats(out)
        self.last_stats_rows = [comm_stats(out.row(b)) for b in range(len(out.alive))] if self.record_row_stats else None
        self.last_comm = _comm_tensors(out)
        return out

    def _encode_and_send(self, obs: PyTorchObs) -> tuple[CommObs, Encoded, Tensor]:
        """The steps before communication that every multi-pass greedy rule (AME's vote, the sender ablation) runs
        once: preprocess, encode, broadcast (the attack, if any, replaces the attacker rows)."""
        net = self.mlp_extractor
        cobs = self.comm_obs(obs)
        enc = net.encode(cobs)
        sent = net.send(cobs, enc, self.action_net.per_agent)
        assert sent is not None
        return cobs, enc, sent

    def _record_greedy_stats(self, stats_fn: Any, out: CommOutput, per_receiver: Tensor, cobs: CommObs) -> None:
        """:attr:`last_stats` (and per row, when recording rows) of a multi-pass greedy rule: ``stats_fn(out,
        per_receiver, hears)`` over the ``hears`` receivers (alive, hearing someone)."""
        hears = (cobs.comm_mask.sum(dim=-1) > 0) & (cobs.alive > 0.5)
        self.last_stats = stats_fn(out, per_receiver, hears)
        self.last_stats_rows = (
            [stats_fn(out.row(b), per_receiver[b : b + 1], hears[b : b + 1]) for b in range(len(hears))]
            if self.record_row_stats
            else None
        )

    def forward(self, obs: PyTorchObs, deterministic: bool = False) -> tuple[Tensor, Tensor, Tensor]:
        out = self.comm_forward(obs)
        # what this forward sent, under an attack: SB3 calls forward() only in collect_rollouts, and
        # TrustCommPPO(reuse_attack_messages=True) stores it in the rollout buffer (sb3_trustcomm.common.sent_cache)
        self.rollout_sent = out.sent.detach() if self.attack is not None and out.sent is not None else None
        distribution = self._get_action_dist_from_latent(out.latent_pi)
        actions = distribution.get_actions(deterministic=deterministic)
        log_prob = distribution.log_prob(actions)
        return actions.reshape((-1, *self.action_space.shape)), self.value_net(out.latent_vf), log_prob  # type: ignore[misc]

    def evaluate_actions(self, obs: PyTorchObs, actions: Tensor) -> tuple[Tensor, Tensor, Tensor | None]:
        if torch.is_grad_enabled() and not self.aux_trainer and not self._warned_plain_trainer:
            # a plain SB3 algorithm (e.g. PPO.load of a TrustCommPPO zip) is taking a gradient step on this policy
            self._warned_plain_trainer = True
            warnings.warn(
                f"{type(self).__name__} is being trained by an algorithm without the auxiliary losses (a plain SB3 "
                "PPO/A2C, e.g. after PPO.load of a TrustCommPPO zip): tom_kl / trust_bce / recon_mse are not applied "
                "and any tom_coef on the model has no effect. Load and train with TrustCommPPO.load / "
                "TrustCommA2C.load (or ignore this for the deliberate no-auxiliary-loss ablation).",
                UserWarning,
                stacklevel=2,
            )
        values, log_prob, entropy, _ = self.evaluate_actions_with_aux(obs, actions, ())
        return values, log_prob, entropy

    def evaluate_actions_with_aux(
        self, obs: PyTorchObs, actions: Tensor, aux_terms: Iterable[str]
    ) -> tuple[Tensor, Tensor, Tensor, dict[str, Tensor]]:
        """SB3's ``evaluate_actions`` plus the requested auxiliary losses from the same forward pass.

        :param aux_terms: subset of ``{"tom_kl", "trust_bce", "recon_mse"}``; terms the network does not support
            (see :attr:`supported_aux_terms`) are absent from the result, unknown names raise ``ValueError``
        :return: values ``(B, 1)``, log_prob ``(B,)``, entropy ``(B,)``, ``{name: scalar loss}``
        """
        terms = frozenset(aux_terms)
        if terms - AUX_TERMS:
            raise ValueError(f"unknown aux term(s) {sorted(terms - AUX_TERMS)}; valid: {sorted(AUX_TERMS)}")
        out = self.comm_forward(obs)
        distribution = self._get_action_dist_from_latent(out.latent_pi)
        aux = self.mlp_extractor.aux_losses(out, terms) if terms else {}
        return self.value_net(out.latent_vf), distribution.log_prob(actions), distribution.entropy(), aux

    def get_distribution(self, obs: PyTorchObs) -> Distribution:
        return self._get_action_dist_from_latent(self.comm_forward(obs).latent_pi)

    def predict_values(self, obs: PyTorchObs) -> Tensor:
        return self.value_net(self.comm_forward(obs).latent_vf)

    # -- introspection --------------------------------------------------------------------------------------------
    @property
    def supported_aux_terms(self) -> frozenset[str]:
        """Aux losses this policy can compute."""
        return self.mlp_extractor.supported_aux_terms

    def action_logits(self, obs: PyTorchObs) -> Tensor:
        """Per-agent action logits ``(B, N, A)`` (for attacks and analysis)."""
        return self.action_net.per_agent(self.comm_forward(obs).latent_pi)

    @property
    def trust_scores(self) -> Tensor | None:
        """Per-sender trust ``eta_j`` ``(B, N)`` of the last forward pass, as the receivers scored what they were
        sent (attack included, 0 for a message that failed sanitation); None for a network without TrustNet or before
        the first forward. Read-only and detached (it is ``last_comm["trust"]``); the evaluation's detection metrics
        read it. For TrustNet as a differentiable function of the messages (white-box attacks), use the view."""
        return self.last_comm.get("trust")

    @property
    def eta_trust(self) -> float | None:
        """Trust threshold of eq. 3 (a sender is blocked when ``eta_j < eta_trust``); None without a trust gate."""
        return None


class TrustCommPolicy(CommActorCriticPolicy):
    """TrustCommNet (ToM + TrustNet + reconstruction + scheduler + GAT). Extra option: ``eta_trust``."""

    network_class = TrustCommNetwork
    mlp_extractor: TrustCommNetwork

    @property
    def eta_trust(self) -> float:  # type: ignore[override]
        """Trust threshold of eq. 3, in ``[0, 1]``; settable (e.g. for a threshold sweep at evaluation)."""
        return self.mlp_extractor.eta_trust

    @eta_trust.setter
    def eta_trust(self, value: float) -> None:
        self.mlp_extractor.eta_trust = value


class TrustCommRobustPolicy(TrustCommPolicy):
    """TrustComm with the ToM consistency bound, message dropout and the sender ablation
    (:mod:`sb3_trustcomm.policies.robust`, threat model there). Extra options: ``tom_radius``, ``message_dropout``,
    ``sender_ablation``. The dropout is on in the training passes only (SB3's rollout :meth:`forward` and
    ``train()``'s :meth:`evaluate_actions_with_aux`), never in :meth:`predict`; the sender ablation only in greedy
    :meth:`predict`. Loads the weights of a TrustComm model (``--init-from``): the modules are TrustComm's."""

    network_class = TrustCommRobustNetwork
    mlp_extractor: TrustCommRobustNetwork

    @property
    def tom_radius(self) -> float:
        """Radius of the consistency bound; settable (e.g. for a sweep at evaluation)."""
        return self.mlp_extractor.tom_radius

    @tom_radius.setter
    def tom_radius(self, value: float) -> None:
        self.mlp_extractor.tom_radius = value

    def _with_dropout(self, fn: Any, *args: Any) -> Any:
        net = self.mlp_extractor
        net.dropout_active = True
        try:
            return fn(*args)
        finally:
            net.dropout_active = False

    def forward(self, obs: PyTorchObs, deterministic: bool = False) -> tuple[Tensor, Tensor, Tensor]:
        return self._with_dropout(super().forward, obs, deterministic)

    def evaluate_actions_with_aux(
        self, obs: PyTorchObs, actions: Tensor, aux_terms: Iterable[str]
    ) -> tuple[Tensor, Tensor, Tensor, dict[str, Tensor]]:
        return self._with_dropout(super().evaluate_actions_with_aux, obs, actions, aux_terms)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> Tensor:
        """Greedy with ``sender_ablation: fallback``: the sender-ablation rule
        (:func:`~sb3_trustcomm.policies.robust.sender_ablation_actions`; the share of hearing receivers that fell back
        is ``sender_fallback_frac`` in :attr:`last_stats`). Otherwise TrustComm's single pass."""
        net = self.mlp_extractor
        if not deterministic or net.config.sender_ablation == "off":
            return super()._predict(observation, deterministic)
        cobs, enc, sent = self._encode_and_send(observation)
        actions, fallback, out = sender_ablation_actions(net, cobs, enc, sent, self.action_net.per_agent)
        self._record_greedy_stats(_fallback_stats, out, fallback, cobs)
        self.last_comm = {**_comm_tensors(out), "sender_fallback": fallback.detach()}
        return actions


class MagicPolicy(CommActorCriticPolicy):
    """MAGIC: scheduler + 2-round GAT, no trust."""

    network_class = MagicNetwork


class IC3NetPolicy(CommActorCriticPolicy):
    """IC3Net: gated mean communication."""

    network_class = IC3NetNetwork


class NoCommPolicy(CommActorCriticPolicy):
    """No communication (independent actors sharing weights, centralised critic)."""

    network_class = NoCommNetwork


class AMEPolicy(CommActorCriticPolicy):
    """AME-style certified baseline (Sun et al., ICLR 2023) over MAGIC's modules: trained on one hashed ablated
    message subset per receiver, acts greedily by majority vote over all ablated policies and logs the vote's
    certified radius (:mod:`sb3_trustcomm.policies.ame`). Extra options: ``ablate_k``, ``max_subsets``."""

    network_class = AMENetwork
    mlp_extractor: AMENetwork

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> Tensor:
        """Greedy: the certified majority vote (certificate in :attr:`last_stats`); stochastic: one ablated policy."""
        if not deterministic:
            return super()._predict(observation, deterministic)
        cobs, enc, sent = self._encode_and_send(observation)
        actions, radius, out = self.mlp_extractor.vote(cobs, enc, sent, self.action_net.per_agent)
        self._record_greedy_stats(_ame_stats, out, radius, cobs)
        self.last_comm = {"ame_certified_radius": radius.detach(), "comm_mask": cobs.comm_mask, "alive": cobs.alive}
        return actions


def _comm_tensors(out: CommOutput) -> dict[str, Tensor]:
    """:attr:`CommActorCriticPolicy.last_comm` of a pass: its graph, trust and masks, detached."""
    return {
        name: value.detach()
        for name in ("trust", "blocked", "valid", "adjacency", "comm_mask", "alive")
        if (value := getattr(out, name)) is not None
    }


def _fallback_stats(out: CommOutput, fallback: Tensor, hears: Tensor) -> dict[str, float]:
    """:func:`comm_stats` of the full pass plus the share of ``hearing_receivers`` that took the all-blocked action."""
    n = hears.sum().clamp_min(1)
    return {
        **comm_stats(out),
        "hearing_receivers": float(hears.sum()),
        "sender_fallback_frac": float((fallback & hears).sum() / n),
    }


def _ame_stats(out: CommOutput, radius: Tensor, hears: Tensor) -> dict[str, float]:
    """:func:`comm_stats` plus the vote's certificate: mean radius and certified share over the
    ``hearing_receivers`` (alive receivers that hear someone; ``radius``, ``hears``: ``(B, N)``)."""
    n = hears.sum().clamp_min(1)
    return {
        **comm_stats(out),
        "hearing_receivers": float(hears.sum()),
        "ame_certified_radius": float((radius * hears).sum() / n),
        "ame_certified_frac": float(((radius >= 1) & hears).sum() / n),
    }


POLICY_ALIASES: dict[str, type[CommActorCriticPolicy]] = {
    "TrustCommPolicy": TrustCommPolicy,
    "TrustCommRobustPolicy": TrustCommRobustPolicy,
    "MagicPolicy": MagicPolicy,
    "IC3NetPolicy": IC3NetPolicy,
    "NoCommPolicy": NoCommPolicy,
    "AMEPolicy": AMEPolicy,
}
"""Policy names usable as strings by our algorithms (``TrustCommPPO("TrustCommPolicy", env)``). Plain SB3 ``PPO`` /
``A2C`` are not changed: give them the class, ``PPO(TrustCommPolicy, env)`` (the no-aux ablation)."""
