"""Communication networks: the pipeline of Fig. 2, top to bottom, shared by the four policies.

::

    encode        h_i = Enc(o_i, phi_i),  m_i = tanh(W h_i)            [+ m_ToM_j = f_ToM(pose history of j)]
    send          attacker rows of m replaced by attack.perturb(...)   (only when an attack is attached)
    sanitize      NaN / inf / out-of-range -> clamped, flagged invalid
    trust         TrustComm only: eta_j = f_Trust(m_j, m_ToM_j), 0 for an invalid message
    gate          TrustComm only, eq. 3: block eta_j < eta_trust (and invalid); per receiver i, a blocked sender's
                  message is rebuilt as f_Rec(m_ToM_j, h_i)
    schedule      G = hard Gumbel-softmax(pair MLP) * comm_mask
    GAT           2 rounds of GAT over G (round 2 without blocked senders)   | IC3Net: gated mean of received messages
    heads         per-agent actor latent (B, N, L); centralised critic latent (B, Lv) (mean over alive agents)

Composition: :meth:`MagicNetwork.communicate` is that pipeline, one line per box. :class:`MagicNetwork` is it without
TrustNet (its trust and gate stages pass every message through); :class:`TrustCommNetwork` = MAGIC + ToM + TrustNet +
reconstruction, it only builds those modules. :class:`IC3NetNetwork` = encoder + gated mean communication;
:class:`NoCommNetwork` = encoder only.

The attack hook (``docs/ARCHITECTURE.md``, attack contract) is called as
``attack.perturb(m, attacker_mask, victim_logits_fn, comm_mask)`` with ``m`` the clean messages ``(B, N, D)``,
``attacker_mask = obs["attacker"] > 0.5`` ``(B, N)``, ``comm_mask`` ``(B, N, N)`` and ``victim_logits_fn(m')``
re-running everything downstream of the message head with messages ``m'`` and returning the per-agent action
logits ``(B, N, A)`` (differentiable w.r.t. ``m'``; the encoding is reused, not recomputed). Only the attacker rows
of what the attack returns are used. The attack's type is :class:`MessageAttackLike` (a ``Protocol``, so this
module does not import ``sb3_trustcomm.attacks``). Hyper-parameters: one frozen dataclass per network,
:attr:`CommNetwork.config_class` (:mod:`sb3_trustcomm.policies.configs`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import inspect
from collections.abc import Callable, Iterator
from dataclasses import dataclass, fields
from typing import Any, ClassVar, NamedTuple, Protocol, runtime_checkable

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from sb3_trustcomm.comm.corruption import MessageCorruption
from sb3_trustcomm.comm.encoder import MessageHead, ObservationEncoder, make_activation
from sb3_trustcomm.comm.gat import GraphAttention
from sb3_trustcomm.comm.ic3net import GatedMeanComm
from sb3_trustcomm.comm.losses import recon_mse, tom_kl, trust_bce
from sb3_trustcomm.comm.reconstruction import Reconstructor, apply_trust_gate
from sb3_trustcomm.comm.sanitize import sanitize_messages
from sb3_trustcomm.comm.scheduler import HardAttentionScheduler, observation_key
from sb3_trustcomm.comm.tom import ToMPredictor
from sb3_trustcomm.comm.trust import TrustNet
from sb3_trustcomm.comm.view import GATE_MODES, CommView, MissingModuleError
from sb3_trustcomm.policies.configs import CommNetConfig, MagicConfig, TrustCommConfig

__all__ = [
    "AUX_TERMS",
    "CommNetwork",
    "CommObs",
    "CommOutput",
    "Encoded",
    "IC3NetNetwork",
    "MagicNetwork",
    "MessageAttackLike",
    "NoCommNetwork",
    "TrustCommNetwork",
    "Verified",
]

AUX_TERMS = frozenset({"tom_kl", "trust_bce", "recon_mse"})
"""Names of the auxiliary losses a network may provide."""

LogitsFn = Callable[[Tensor], Tensor]


@runtime_checkable
class MessageAttackLike(Protocol):
    """What the networks call on an attack (``sb3_trustcomm.attacks.MessageAttack`` implements it).

    ``perturb`` returns the sent messages ``(B, N, D)``; only the attacker rows are used. An attack whose ``perturb``
    also takes ``view=`` receives the read-only :class:`~sb3_trustcomm.comm.view.CommView` of the pass; one with a
    ``requires`` attribute (names of ``CommView`` fields) is refused by a network that lacks them.
    """

    def perturb(self, messages: Tensor, attacker_mask: Tensor, victim_logits_fn: LogitsFn, comm_mask: Tensor, /) -> Tensor: ...


class CommObs(NamedTuple):
    """The Dict observation as float tensors (``docs/ARCHITECTURE.md``, observation contract)."""

    obs: Tensor  # (B, N, obs_dim)
    pose: Tensor  # (B, N, P)
    pose_history: Tensor  # (B, N, Hist, P)
    comm_mask: Tensor  # (B, N, N), 0 on the diagonal and for dead agents (enforced)
    alive: Tensor  # (B, N)
    attacker: Tensor  # (B, N); read by the attack hook only

    @classmethod
    def from_dict(cls, obs: dict[str, Tensor]) -> CommObs:
        """Build from SB3's preprocessed dict; re-imposes ``comm_mask <= alive_i alive_j (1 - I)``."""
        alive = obs["alive"].float()
        n = alive.shape[1]
        eye = torch.eye(n, dtype=alive.dtype, device=alive.device)
        comm = (obs["comm_mask"].float() > 0.5).float() * (1.0 - eye) * alive.unsqueeze(2) * alive.unsqueeze(1)
        attacker = obs["attacker"].float() if "attacker" in obs else torch.zeros_like(alive)
        return cls(obs["obs"].float(), obs["pose"].float(), obs["pose_history"].float(), comm, alive, attacker)


class Encoded(NamedTuple):
    """What each agent computes before communicating."""

    h: Tensor  # (B, N, H) encoded observations
    messages: Tensor | None  # (B, N, D) clean messages in (-1, 1); None without communication
    predicted: Tensor | None  # (B, N, D) ToM-predicted messages m_ToM; TrustComm only
    key: Tensor | None  # (B,) observation hash for the scheduler's Gumbel noise


@dataclass
class CommOutput:
    """Latents for the heads plus the aux-loss ingredients and masks of one forward pass."""

    latent_pi: Tensor  # (B, N, L) per-agent actor latent
    latent_vf: Tensor  # (B, Lv) centralised critic latent
    h: Tensor  # (B, N, H)
    alive: Tensor  # (B, N)
    comm_mask: Tensor  # (B, N, N)
    messages: Tensor | None = None  # (B, N, D) clean messages
    sent: Tensor | None = None  # (B, N, D) after the attack hook (may be non-finite)
    received: Tensor | None = None  # (B, N, D) sanitised sent messages
    valid: Tensor | None = None  # (B, N) bool, message was finite and in range
    adjacency: Tensor | None = None  # (B, N, N) scheduled / gated graph, <= comm_mask
    predicted: Tensor | None = None  # (B, N, D) m_ToM
    trust: Tensor | None = None  # (B, N) eta_j (0 for invalid messages)
    blocked: Tensor | None = None  # (B, N) bool, eta_j < eta_trust or invalid
    reconstructed: Tensor | None = None  # (B, N, N, D) f_Rec output [receiver, sender]

    def row(self, b: int) -> CommOutput:
        """Batch row ``b`` as a one-row :class:`CommOutput` (every tensor sliced ``[b : b + 1]``), e.g. for
        :func:`comm_stats` per env in a vectorised evaluation."""
        return CommOutput(**{f.name: None if (v := getattr(self, f.name)) is None else v[b : b + 1] for f in fields(self)})


class Verified(NamedTuple):
    """What the trust and gate stages hand to the scheduler (MAGIC: the received messages, the rest None)."""

    used: Tensor  # (B, N, D) received messages, or (B, N, N, D) per receiver once the gate has rebuilt blocked ones
    trust: Tensor | None  # (B, N) eta_j, 0 for invalid messages
    blocked: Tensor | None  # (B, N) bool, eta_j < eta_trust or invalid
    reconstructed: Tensor | None  # (B, N, N, D) f_Rec output [receiver, sender]


def _masked_mean(x: Tensor, weight: Tensor) -> Tensor:
    """Mean of ``x`` ``(B, N, F)`` over agents with ``weight`` ``(B, N)``; zeros where the weight sums to 0."""
    w = weight.unsqueeze(-1)
    return (x * w).sum(dim=1) / w.sum(dim=1).clamp_min(1.0)


class CommNetwork(nn.Module):
    """Base: encoder, (optional) message head, attack hook, actor/critic latents. Subclasses define ``communicate``.

    :param n_agents: ``N``
    :param obs_dim: local observation size
    :param pose_dim: pose size ``P`` (4)
    :param config: hyper-parameters, the fields of :attr:`config_class` (an unknown name or a bad value raises
        ``ValueError`` naming it)
    """

    uses_messages: ClassVar[bool] = True
    config_class: ClassVar[type[CommNetConfig]] = CommNetConfig
    config: CommNetConfig

    def __init__(self, n_agents: int, obs_dim: int, pose_dim: int, **config: Any) -> None:
        super().__init__()
        self.config = self.config_class.from_kwargs(config)
        cfg = self.config
        self.n_agents = n_agents
        self.hidden_dim, self.msg_dim = cfg.hidden_dim, cfg.msg_dim
        self.latent_dim_pi, self.latent_dim_vf = cfg.latent_dim, cfg.critic_dim
        self.encoder = ObservationEncoder(obs_dim, pose_dim, self.hidden_dim, cfg.activation)
        self.message_head = MessageHead(self.hidden_dim, self.msg_dim) if self.uses_messages else None
        self.set_attack(None)

    # -- attack hook (plain attribute: never in the state_dict) -------------------------------------------------
    @property
    def attack(self) -> MessageAttackLike | None:
        """The attached message attack or None."""
        return self.__dict__["_attack"]

    def set_attack(self, attack: MessageAttackLike | None) -> None:
        """Attach (or with None detach) an attack implementing ``perturb``; stored outside the module tree.

        :raises MissingModuleError: when the attack declares ``requires`` (fields of :class:`CommView`, e.g.
            ``{"trust", "predicted"}``) that this network does not provide; the message names both.
        """
        if attack is not None and not callable(getattr(attack, "perturb", None)):
            raise TypeError(f"an attack must have a callable perturb(...) method, got {type(attack).__name__}")
        needs = frozenset(getattr(attack, "requires", ()) or ())
        missing = sorted(needs - self.view_fields) if self.uses_messages else []
        if missing:
            raise MissingModuleError(
                f"attack {getattr(attack, 'name', type(attack).__name__)!r} needs {', '.join(missing)} (a ToM "
                f"predictor and TrustNet), which policy network {type(self).__name__!r} does not have"
            )
        takes_view = False
        if attack is not None:
            try:
                takes_view = "view" in inspect.signature(attack.perturb).parameters
            except (TypeError, ValueError):
                takes_view = False
        object.__setattr__(self, "_attack", attack)
        object.__setattr__(self, "_attack_takes_view", takes_view)

    # -- read-only white-box view (sb3_trustcomm.comm.view) --------------------------------------------------------
    #: optional :class:`CommView` fields this network provides
    view_fields: ClassVar[frozenset[str]] = frozenset()
    #: ``gate`` values accepted by :meth:`communicate`
    gate_modes: ClassVar[tuple[str, ...]] = ("hard",)

    def victim_logits(
        self, obs: CommObs, enc: Encoded, messages: Tensor, action_logits: LogitsFn, gate: str = "hard",
        temperature: float = 0.05,
    ) -> Tensor:  # fmt: skip
        """Per-agent logits ``(B, N, A)`` when ``messages`` ``(B, N, D)`` are sent (encoding reused)."""
        if gate not in self.gate_modes:
            raise ValueError(f"{type(self).__name__} has no trust gate: gate must be one of {self.gate_modes}, got {gate!r}")
        return action_logits(self.communicate(obs, enc, messages, gate=gate, temperature=temperature).latent_pi)

    @contextlib.contextmanager
    def attack_pass(self) -> Iterator[None]:
        """Inside: the learned graph's training-only surrogate gradients (``GraphAttention``'s marginal gradient, the
        scheduler's price) are off, so an attack differentiates the same function in a rollout (eval mode) and in
        ``train()``'s recomputation (train mode), and a deterministic attack sends the same messages in both (PPO's
        first ratio stays 1). The forward values are the same either way."""
        layers = self.__dict__.get("_surrogate_layers")
        if layers is None:  # the module tree is fixed after construction: walk it once, not on every attack step
            layers = [m for m in self.modules() if hasattr(m, "surrogate_gradients")]
            self.__dict__["_surrogate_layers"] = layers
        saved = [m.surrogate_gradients for m in layers]
        for m in layers:
            m.surrogate_gradients = False
        try:
            yield
        finally:
            for m, value in zip(layers, saved, strict=True):
                m.surrogate_gradients = value

    def view(self, obs: CommObs, enc: Encoded, action_logits: LogitsFn) -> CommView:
        """The read-only :class:`CommView` of this forward pass (``enc.messages`` must exist)."""
        assert enc.messages is not None

        def victim_logits(messages: Tensor, gate: str = "hard", temperature: float = 0.05) -> Tensor:
            with self.attack_pass():
                return self.victim_logits(obs, enc, messages, action_logits, gate, temperature)

        return CommView(type(self).__name__, enc.messages.detach(), obs.comm_mask, victim_logits, gate_modes=self.gate_modes)

    # -- pipeline --------------------------------------------------------------------------------------------------
    def forward(self, obs: CommObs, action_logits: LogitsFn | None = None) -> CommOutput:
        """Full pipeline. ``action_logits`` maps an actor latent ``(B, N, L)`` to logits ``(B, N, A)`` (the
        policy's action head); it is only needed when an attack is attached."""
        enc = self.encode(obs)
        sent = self.send(obs, enc, action_logits)
        return self.communicate(obs, enc, sent)

    def encode(self, obs: CommObs) -> Encoded:
        """``h_i`` and the clean messages ``m_i``."""
        h = self.encoder(obs.obs, obs.pose)
        messages = self.message_head(h) if self.message_head is not None else None
        return Encoded(h, messages, None, None)

    def send(self, obs: CommObs, enc: Encoded, action_logits: LogitsFn | None) -> Tensor | None:
        """Broadcast step: the attack (if any) replaces the attacker rows of the clean messages."""
        clean = enc.messages
        if clean is None or self.attack is None:
            return clean
        if action_logits is None:
            raise ValueError("an attached attack needs the policy's action_logits callable")

        def victim_logits_fn(messages: Tensor) -> Tensor:
            with self.attack_pass():
                return self.victim_logits(obs, enc, messages, action_logits)

        attacker_mask = obs.attacker > 0.5
        assert self.attack is not None
        if self.__dict__.get("_attack_takes_view", False):
            view = self.view(obs, enc, action_logits)
            sent = self.attack.perturb(clean, attacker_mask, victim_logits_fn, obs.comm_mask, view=view)
        else:
            sent = self.attack.perturb(clean, attacker_mask, victim_logits_fn, obs.comm_mask)
        if not isinstance(sent, Tensor) or sent.shape != clean.shape:
            shape = tuple(sent.shape) if isinstance(sent, Tensor) else type(sent).__name__
            raise ValueError(
                f"attack {type(self.attack).__name__}.perturb returned messages of shape {shape}, "
                f"expected (B, N, D) = {tuple(clean.shape)}"
            )
        return torch.where(attacker_mask.unsqueeze(-1), sent.to(clean.dtype), clean)

    def communicate(
        self, obs: CommObs, enc: Encoded, sent: Tensor | None, gate: str = "hard", temperature: float = 0.05
    ) -> CommOutput:
        """Everything after the broadcast; differentiable w.r.t. ``sent``. ``gate``/``temperature``: how a trust
        gate is differentiated (only TrustComm has one; see :func:`~sb3_trustcomm.comm.reconstruction.apply_trust_gate`)."""
        raise NotImplementedError

    # -- heads -----------------------------------------------------------------------------------------------------
    def _build_heads(self, feature_dim: int) -> None:
        act = self.config.activation
        self.actor = nn.Sequential(nn.Linear(feature_dim, self.latent_dim_pi), make_activation(act))
        self.critic = nn.Sequential(
            nn.Linear(feature_dim + 1, self.latent_dim_vf),
            make_activation(act),
            nn.Linear(self.latent_dim_vf, self.latent_dim_vf),
            make_activation(act),
        )

    def heads(self, features: Tensor, alive: Tensor) -> tuple[Tensor, Tensor]:
        """:param features: ``(B, N, F)``; :param alive: ``(B, N)``;
        :return: actor latent ``(B, N, L)``, centralised critic latent ``(B, Lv)`` (mean over alive agents and the
        alive fraction: CTDE)"""
        pooled = torch.cat([_masked_mean(features, alive), alive.mean(dim=1, keepdim=True)], dim=-1)
        return self.actor(features), self.critic(pooled)

    def reset_special_parameters(self) -> None:
        """Re-apply initialisations that a generic (orthogonal) re-initialisation overwrote."""

    # -- aux losses ------------------------------------------------------------------------------------------------
    @property
    def supported_aux_terms(self) -> frozenset[str]:
        """Aux-loss names this network can compute."""
        return frozenset()

    def aux_losses(self, out: CommOutput, terms: frozenset[str]) -> dict[str, Tensor]:
        """Aux losses among ``terms`` that this network supports (others are skipped)."""
        return {}


class MagicNetwork(CommNetwork):
    """MAGIC: encoder + hard-attention scheduler + 2 rounds of GAT (Niu et al., AAMAS 2021).

    :meth:`communicate` is the whole pipeline of Fig. 2 after the broadcast. Without TrustNet (``trust_net is
    None``, MAGIC) its trust and gate stages pass every received message through; :class:`TrustCommNetwork` only
    builds ``tom``, ``trust_net`` and ``reconstructor``.
    """

    config_class: ClassVar[type[CommNetConfig]] = MagicConfig
    config: MagicConfig

    def __init__(self, n_agents: int, obs_dim: int, pose_dim: int, **config: Any) -> None:
        super().__init__(n_agents, obs_dim, pose_dim, **config)
        cfg, hid, d = self.config, self.hidden_dim, self.msg_dim
        # the trust stage's modules: None here (MAGIC), built by TrustCommNetwork (registered after the heads, so the
        # parameter order, hence seeded initialisation and state_dict keys, are those of the earlier versions)
        self.tom: ToMPredictor | None = None
        self.trust_net: TrustNet | None = None
        self.reconstructor: Reconstructor | None = None
        self.scheduler = HardAttentionScheduler(
            hid, d, cfg.sched_hidden, cfg.gumbel_tau, cfg.gumbel_noise, cfg.activation, cfg.sched_cost
        )
        # round 1: receivers query with h_i, senders are the (received) messages, self-loop = own message
        grad = cfg.sched_gradient
        self.gat1 = GraphAttention(
            hid, cfg.gat_hidden, cfg.gat_heads, concat=True, self_loop=True, sender_dim=d, adj_gradient=grad
        )
        # round 2: the round-1 outputs propagate once more over the graph
        self.gat2 = GraphAttention(self.gat1.output_dim, hid, 1, concat=False, self_loop=True, adj_gradient=grad)
        self._build_heads(2 * hid)

    def encode(self, obs: CommObs) -> Encoded:
        """``h_i``, ``m_i``, the scheduler's observation key and (with a ToM predictor) ``m_ToM``; the ToM prediction
        depends on poses only, so an attack's re-runs reuse it."""
        enc = super().encode(obs)
        if self.scheduler.gumbel_noise == "obs_hash":
            enc = enc._replace(key=observation_key([obs.obs, obs.pose]))
        if self.tom is not None:
            enc = enc._replace(predicted=self.tom(obs.pose_history))
        return enc

    def communicate(
        self, obs: CommObs, enc: Encoded, sent: Tensor | None, gate: str = "hard", temperature: float = 0.05
    ) -> CommOutput:
        """Fig. 2 after the broadcast, one line per box; differentiable w.r.t. ``sent``. ``gate`` / ``temperature``:
        how eq. 3's hard gate is differentiated (:func:`~sb3_trustcomm.comm.reconstruction.apply_trust_gate`)."""
        assert sent is not None and enc.messages is not None
        received, valid = sanitize_messages(sent)
        trust = self.trust_scores(received, valid, enc)
        verified = self.gate(received, valid, trust, enc, gate, temperature)
        adjacency = self.schedule(obs, enc, verified.used)
        c = F.elu(self.gat1(enc.h, adjacency, senders=verified.used, self_sender=enc.messages))
        c = self.gat2(c, self.second_round_graph(obs, adjacency, verified.blocked))
        latent_pi, latent_vf = self.heads(torch.cat([enc.h, c], dim=-1), obs.alive)
        return CommOutput(
            latent_pi=latent_pi,
            latent_vf=latent_vf,
            h=enc.h,
            alive=obs.alive,
            comm_mask=obs.comm_mask,
            messages=enc.messages,
            sent=sent,
            received=received,
            valid=valid,
            adjacency=adjacency,
            predicted=enc.predicted,
            trust=verified.trust,
            blocked=verified.blocked,
            reconstructed=verified.reconstructed,
        )

    # -- the stages ------------------------------------------------------------------------------------------------
    def trust_scores(self, received: Tensor, valid: Tensor, enc: Encoded) -> Tensor | None:
        """TrustNet: ``eta_j = f_Trust(m_j, m_ToM_j)`` ``(B, N)``, 0 for an invalid message; None without TrustNet.
        The same function scores messages for the forward pass and for the attacks' :class:`CommView`."""
        if self.trust_net is None:
            return None
        assert enc.predicted is not None
        return torch.where(valid, self.trust_net(received, enc.predicted), torch.zeros_like(valid, dtype=received.dtype))

    def gate(
        self, received: Tensor, valid: Tensor, trust: Tensor | None, enc: Encoded, gate: str, temperature: float
    ) -> Verified:
        """Eq. 3: block senders with ``eta_j < eta_trust`` (and invalid ones) and give every receiver ``i`` the
        reconstruction ``f_Rec(m_ToM_j, h_i)`` in their place. ``f_Rec`` reads ``h_i`` where the paper writes
        ``o_i``: the encoder's summary of ``o_i``, already computed. Without TrustNet every message is used as is."""
        if trust is None:
            return Verified(received, None, None, None)
        assert self.reconstructor is not None and enc.predicted is not None
        reconstructed = self.reconstructor(enc.predicted, enc.h)
        used, blocked = apply_trust_gate(received, trust, reconstructed, self.eta_trust, valid, gate, temperature)
        return Verified(used, trust, blocked, reconstructed)

    def schedule(self, obs: CommObs, enc: Encoded, used: Tensor) -> Tensor:
        """Round-1 graph ``G`` ``(B, N, N)``: ``comm_mask`` (``graph="complete"``) or the Gumbel scheduler's."""
        if self.config.graph == "complete":
            return obs.comm_mask
        return self.scheduler(enc.h, used, obs.comm_mask, enc.key)

    def second_round_graph(self, obs: CommObs, adjacency: Tensor, blocked: Tensor | None) -> Tensor:
        """Round-2 graph: ``G`` without blocked senders (their round-1 output is not reconstructed, so a blocked
        sender is not heard in round 2 either)."""
        return adjacency if blocked is None else adjacency * (~blocked).unsqueeze(1).to(adjacency.dtype)

    @property
    def eta_trust(self) -> float | None:
        """Trust threshold of eq. 3; None without TrustNet."""
        return None


class TrustCommNetwork(MagicNetwork):
    """TrustCommNet: MAGIC + ToM predictor + TrustNet + blocking/reconstruction (eq. 3)."""

    config_class: ClassVar[type[CommNetConfig]] = TrustCommConfig
    config: TrustCommConfig

    view_fields: ClassVar[frozenset[str]] = frozenset({"predicted", "trust", "trust_logits", "eta_trust"})
    gate_modes: ClassVar[tuple[str, ...]] = GATE_MODES

    def __init__(self, n_agents: int, obs_dim: int, pose_dim: int, **config: Any) -> None:
        super().__init__(n_agents, obs_dim, pose_dim, **config)
        cfg = self.config
        self.tom = ToMPredictor(pose_dim, self.msg_dim, cfg.tom_hidden)
        self.trust_net = TrustNet(self.msg_dim, cfg.trust_hidden, cfg.activation, cfg.init_trust)
        self.reconstructor = Reconstructor(self.msg_dim, self.hidden_dim, cfg.rec_hidden, cfg.activation)
        self.corruption = MessageCorruption(p_corrupt=cfg.p_corrupt)

    @property
    def eta_trust(self) -> float:
        """Trust threshold ``eta_trust`` in ``[0, 1]`` (eq. 3); settable (a new config is validated and stored)."""
        return self.config.eta_trust

    @eta_trust.setter
    def eta_trust(self, value: float) -> None:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"eta_trust must be a float in [0, 1], got {value!r}")
        self.config = dataclasses.replace(self.config, eta_trust=float(value))

    def view(self, obs: CommObs, enc: Encoded, action_logits: LogitsFn) -> CommView:
        """Adds the ToM prediction, TrustNet (through sanitation, as the policy applies it) and ``eta_trust``."""
        assert enc.predicted is not None
        detached = enc._replace(predicted=enc.predicted.detach())

        def trust(messages: Tensor) -> Tensor:
            scores = self.trust_scores(*sanitize_messages(messages), detached)
            assert scores is not None
            return scores

        def trust_logits(messages: Tensor) -> Tensor:
            return self.trust_net.logits(sanitize_messages(messages)[0], detached.predicted)

        base = super().view(obs, enc, action_logits)
        return dataclasses.replace(
            base, predicted=detached.predicted, trust=trust, trust_logits=trust_logits, eta_trust=self.eta_trust,
            gate_modes=self.gate_modes,
        )  # fmt: skip

    def reset_special_parameters(self) -> None:
        self.trust_net.reset_output_layer()

    @property
    def supported_aux_terms(self) -> frozenset[str]:
        return AUX_TERMS

    def aux_losses(self, out: CommOutput, terms: frozenset[str]) -> dict[str, Tensor]:
        """``tom_kl`` (eq. 4, clean messages as target), ``trust_bce`` (TrustNet on randomly corrupted clean
        messages in a side pass, inputs detached, so only TrustNet learns from it), ``recon_mse`` (``f_Rec``
        against the clean message, over in-range pairs)."""
        assert out.messages is not None and out.predicted is not None and out.reconstructed is not None
        aux: dict[str, Tensor] = {}
        if "tom_kl" in terms:
            aux["tom_kl"] = tom_kl(out.messages, out.predicted, out.alive)
        if "trust_bce" in terms:
            corrupted, is_corrupted = self.corruption(out.messages.detach())
            trust = self.trust_net(corrupted, out.predicted.detach())
            aux["trust_bce"] = trust_bce(trust, is_corrupted, out.alive)
        if "recon_mse" in terms:
            aux["recon_mse"] = recon_mse(out.reconstructed, out.messages.detach(), out.comm_mask)
        return aux


class IC3NetNetwork(CommNetwork):
    """IC3Net: encoder + gated mean communication, one pass (Singh et al., ICLR 2019)."""

    def __init__(self, n_agents: int, obs_dim: int, pose_dim: int, **config: Any) -> None:
        super().__init__(n_agents, obs_dim, pose_dim, **config)
        self.comm = GatedMeanComm(self.hidden_dim, self.msg_dim)
        self.comm_act = make_activation(self.config.activation)
        self._build_heads(2 * self.hidden_dim)

    def communicate(
        self, obs: CommObs, enc: Encoded, sent: Tensor | None, gate: str = "hard", temperature: float = 0.05
    ) -> CommOutput:
        """Sanitize, gated mean of the received messages, heads."""
        assert sent is not None
        received, valid = sanitize_messages(sent)
        h_comm, adjacency = self.comm(enc.h, received, obs.comm_mask)
        latent_pi, latent_vf = self.heads(torch.cat([enc.h, self.comm_act(h_comm)], dim=-1), obs.alive)
        return CommOutput(
            latent_pi=latent_pi,
            latent_vf=latent_vf,
            h=enc.h,
            alive=obs.alive,
            comm_mask=obs.comm_mask,
            messages=enc.messages,
            sent=sent,
            received=received,
            valid=valid,
            adjacency=adjacency,
        )


class NoCommNetwork(CommNetwork):
    """No communication: each agent acts from its own encoding (the critic is still centralised)."""

    uses_messages: ClassVar[bool] = False  # msg_dim is accepted (shared base option) but unused

    def __init__(self, n_agents: int, obs_dim: int, pose_dim: int, **config: Any) -> None:
        super().__init__(n_agents, obs_dim, pose_dim, **config)
        self._build_heads(self.hidden_dim)

    def communicate(
        self, obs: CommObs, enc: Encoded, sent: Tensor | None, gate: str = "hard", temperature: float = 0.05
    ) -> CommOutput:
        """Heads on the own encoding."""
        latent_pi, latent_vf = self.heads(enc.h, obs.alive)
        return CommOutput(latent_pi=latent_pi, latent_vf=latent_vf, h=enc.h, alive=obs.alive, comm_mask=obs.comm_mask)


def comm_stats(out: CommOutput) -> dict[str, float]:
    """Detached summary floats of one forward pass (``policy.last_stats``).

    Ratios (each next to the count it is a share of, so that :class:`~sb3_trustcomm.comm.stats.StatsPool` can pool
    them over steps as ratios of sums): ``attacked_frac`` / ``invalid_frac``: share of the ``alive_agents`` whose sent
    message differs from the clean one / failed sanitation; ``adjacency_density``: scheduled (or gated) pairs over the
    ``in_range_pairs`` (``comm_mask``: in range, both alive, no self pair); ``trust_mean`` / ``blocked_frac``: mean
    trust / blocked share over received messages (in-range pairs), TrustComm only; ``attacker_scheduled_share``: share
    of the ``attacked_senders`` (alive agents whose sent message the attack changed) that the graph delivers to at
    least one receiver (a column of the adjacency with an edge). Keys a network has no notion of are absent.
    """
    with torch.no_grad():
        alive = out.alive
        n_alive_raw = alive.sum()
        n_alive = n_alive_raw.clamp_min(1.0)
        comm = out.comm_mask
        n_pairs_raw = comm.sum()
        n_pairs = n_pairs_raw.clamp_min(1.0)
        names: list[str] = []
        values: list[Tensor] = []
        changed: Tensor | None = None
        if out.messages is not None and out.sent is not None and out.valid is not None:
            changed = (out.sent != out.messages).any(dim=-1).to(alive.dtype) * alive
            names += ["alive_agents", "attacked_frac", "invalid_frac"]
            values += [n_alive_raw, changed.sum() / n_alive, ((~out.valid).to(alive.dtype) * alive).sum() / n_alive]
        if out.adjacency is not None or out.trust is not None:
            names.append("in_range_pairs")
            values.append(n_pairs_raw)
        if out.adjacency is not None:
            names.append("adjacency_density")
            values.append(out.adjacency.sum() / n_pairs)
            if changed is not None:
                scheduled = (out.adjacency.detach().sum(dim=1) > 0).to(alive.dtype)  # (B, N): sender j heard by someone
                n_attacked = changed.sum()
                names += ["attacked_senders", "attacker_scheduled_share"]
                values += [n_attacked, (changed * scheduled).sum() / n_attacked.clamp_min(1.0)]
        if out.trust is not None and out.blocked is not None:
            names += ["trust_mean", "blocked_frac"]
            values += [
                (out.trust.unsqueeze(1) * comm).sum() / n_pairs,
                (out.blocked.unsqueeze(1).to(comm.dtype) * comm).sum() / n_pairs,
            ]
        if not values:
            return {}
        return dict(zip(names, torch.stack(values).tolist(), strict=True))
