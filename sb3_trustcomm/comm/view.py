"""Read-only white-box view of a communication policy, for adaptive attacks and analysis.

An adaptive attacker (Carlini & Wagner 2017; Athalye et al. 2018; Tramer et al. 2020) must know the defence. Rather
than reaching into the defence's private attributes, the network hands every attack one :class:`CommView` per forward
pass: plain tensors and callables over the *current* batch, nothing that can modify the policy. Shapes: ``B`` batch
rows, ``N`` agents, ``D`` message dim, ``A`` actions.

Fields (``None`` when the policy has no such module, see :attr:`CommView.available`):

* ``method``: the network class name (``"TrustCommNetwork"``, ``"MagicNetwork"``, ...), for error messages;
* ``messages``: ``(B, N, D)`` the clean messages (message head output, in (-1, 1));
* ``comm_mask``: ``(B, N, N)`` receiver x sender;
* ``victim_logits(messages, gate="hard", temperature=0.05)``: ``(B, N, A)`` action logits of every agent when
  ``messages`` are sent, differentiable w.r.t. ``messages``. ``gate`` (TrustComm only, see
  :func:`~sb3_trustcomm.comm.reconstruction.apply_trust_gate`) picks how the hard trust gate of eq. 3 is
  differentiated; the forward value is the real policy's for ``"hard"``, ``"bpda"`` and ``"straight_through"``;
* ``predicted``: ``(B, N, D)`` ToM prediction ``m_ToM_j`` of every sender's message (what the receivers expect);
* ``trust(messages)``: ``(B, N)`` ``eta_j`` per sender after sanitation (0 for invalid messages), differentiable;
* ``trust_logits(messages)``: ``(B, N)`` TrustNet's pre-sigmoid output (better conditioned for penalties);
* ``eta_trust``: the gate threshold (a sender is blocked when ``eta_j < eta_trust`` or its message is invalid);
* ``gate_modes``: the ``gate`` values ``victim_logits`` accepts.
* ``tom_radius``: the radius of the ToM consistency bound (``TrustCommRobustNetwork``; None elsewhere).

The view is built by ``CommNetwork.view`` inside the forward pass and passed to
``attack.perturb(..., view=view)``; users get one with ``policy.comm_view(obs)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from torch import Tensor

__all__ = ["GATE_MODES", "CommView", "MissingModuleError", "VictimLogitsWithGate"]

GATE_MODES = ("hard", "bpda", "straight_through", "soft")
"""How the trust gate is differentiated: ``hard`` (exact; zero gradient through a blocked sender), ``bpda`` (forward
exact, backward as if no message were blocked: Athalye et al.'s identity approximation), ``straight_through`` (forward
exact, backward through the soft gate ``sigmoid((eta - eta_trust) / T)``, so the trust score's gradient reaches the
attacker), ``soft`` (forward and backward through the soft gate: a surrogate, not the real policy)."""

VictimLogitsWithGate = Callable[..., Tensor]
"""``(messages (B, N, D), gate: str = "hard", temperature: float = 0.05) -> logits (B, N, A)``."""


class MissingModuleError(ValueError):
    """An attack needs a module (e.g. TrustNet) that the attacked policy does not have."""


@dataclass(frozen=True)
class CommView:
    """Read-only view of one forward pass of a communication policy (see the module docstring)."""

    method: str
    messages: Tensor
    comm_mask: Tensor
    victim_logits: VictimLogitsWithGate
    predicted: Tensor | None = None
    trust: Callable[[Tensor], Tensor] | None = None
    trust_logits: Callable[[Tensor], Tensor] | None = None
    eta_trust: float | None = None
    gate_modes: tuple[str, ...] = ("hard",)
    #: TrustCommRobust only: every received message is projected onto ``[m_ToM - r, m_ToM + r]`` (l_inf radius
    #: ``r``) before anything reads it; the white-box attacks search the image of their budget under that projection
    tom_radius: float | None = None

    @property
    def available(self) -> frozenset[str]:
        """Names of the optional fields this policy provides (``predicted``, ``trust``, ``trust_logits``,
        ``eta_trust``)."""
        return frozenset(k for k in ("predicted", "trust", "trust_logits", "eta_trust") if getattr(self, k) is not None)

    def require(self, fields: frozenset[str] | set[str] | tuple[str, ...], attack: str) -> None:
        """:raises MissingModuleError: naming the attack, the policy and the missing fields."""
        missing = sorted(set(fields) - self.available)
        if missing:
            raise MissingModuleError(
                f"attack {attack!r} needs {', '.join(missing)} (a ToM predictor and TrustNet), which policy network "
                f"{self.method!r} does not have; use it on a TrustComm policy"
            )
