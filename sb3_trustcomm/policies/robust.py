"""TrustCommRobust: TrustComm whose receivers believe a message only as far as the sender's observed pose history
supports it, and whose fallback for a blocked sender is trained by message dropout (issue 25).

Why: an attacker who knows TrustNet sends, each step, the most harmful in-budget message that stays above
``eta_trust`` (``adaptive_pgd``) or gets itself blocked on purpose (``selective``, ``hybrid``), and takes TrustComm
below the team that does not communicate (``docs/notes/worst-case-ensemble.md``). TrustNet ranks the attacker
lower, but a fixed threshold leaves a large set of trusted and harmful messages. Two changes to the receiver, no new
parameter (so a TrustComm checkpoint loads into it, ``--init-from``):

* **ToM consistency bound** (``tom_radius`` ``r``). Every received message, after sanitation, is projected onto the
  ``l_inf`` box ``[m_ToM_j - r, m_ToM_j + r]`` around the receiver's own prediction of it, ``m_ToM_j =
  f_ToM(pose history of j)``; TrustNet, the gate, the scheduler and both GAT rounds read only the projected
  message. The pose history is what the receiver observes of ``j`` itself: the attacker controls ``j``'s messages,
  not its past trajectory, so the prediction is out of the attacker's reach and whatever it sends, a receiver
  believes at most ``r`` per entry away from what ``j``'s motion predicts. This bounds each sender's influence in
  message space (a message that says something the motion does not support is cut back to the nearest message it
  does support); it is not a bound on the action.
* **Message dropout** (``message_dropout`` ``p``). In the training passes (SB3's rollout ``forward`` and
  ``train()``'s ``evaluate_actions``) each sender is blocked with probability ``p`` (its message replaced by
  ``f_Rec(m_ToM_j, h_i)`` for round 1 and dropped from round 2, exactly as a sender TrustNet blocks), drawn from a
  hash of the observation, so that the rollout and the training pass block the same senders and PPO's first ratio
  stays 1. This trains the fallback that an attacker triggers by getting itself blocked. Never when acting
  (``predict``), hence never in an evaluation.

* **Sender ablation** (``sender_ablation: fallback``, when acting greedily). Besides the pass on the messages as
  received, the receiver runs one pass per other sender ``j`` with ``j`` blocked (everywhere: round 1 reads
  ``f_Rec(m_ToM_j, h_i)`` in its place and round 2 drops it, so nothing of ``j``'s message reaches anyone) and one
  with every sender blocked. A receiver whose greedy action is the same in the full pass and in every single-sender
  ablation acts on it; a receiver whose action some single sender decides acts as with every sender blocked
  (:func:`sender_ablation_actions`).

  *What this certifies* (one attacker ``j*``, any message, NaN included): the pass with ``j*`` blocked reads nothing
  of ``j*``'s message, and neither does the all-blocked pass. If no single sender decides receiver ``i``'s action,
  its action equals the one with ``j*`` blocked; otherwise it is the all-blocked one. So whatever ``j*`` sends,
  ``i`` acts ``a_i(-j*)`` or ``a_i(-all)``: two actions ``j*``'s message cannot change. The attacker keeps one
  lever, which of the two (by flipping the full pass or not), and can pull it at the steps it chooses; the
  certificate bounds the action set, not the episode's success, and it does not hold for two or more attackers (two
  of them can agree on an action neither ablation removes). Cost: one extra communication pass per greedy step, over
  ``N + 1`` stacked copies of the batch (one encode). In training (rollout ``forward``, ``train()``) nothing changes.

Invalid messages (NaN, inf, outside ``[-1, 1]``) are flagged by sanitation and blocked, as in TrustComm: the team
acts as when that sender is blocked.

**Threat model** (the package's, ``docs/attacks.md``): one or more attacker agents (``--attackers`` /
``--n-attackers``) control only the messages they send (any value, NaN included); a budgeted attacker sends within
``epsilon`` (``l_inf``) of its clean message, inside the message box. It knows everything (weights, ``eta_trust``,
``tom_radius``, the ToM prediction) through the policy's :class:`~sb3_trustcomm.comm.view.CommView`. It cannot change
its own actions, its pose history or what the receivers observe; the receivers sense their own observation and the
pose histories of all agents. The defence never reads the observation's ``attacker`` flag. The band's guarantee is
*empirical* (measured against the ``worst_case`` ensemble, whose white-box members search the image of their budget
under the projection, :meth:`sb3_trustcomm.attacks.adaptive._Context.project`), not certified: a message inside the
band can still flip an action. The sender ablation's is the certificate above (one attacker, on the action set).
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import torch
from torch import Tensor

from sb3_trustcomm.comm.sanitize import sanitize_messages
from sb3_trustcomm.comm.scheduler import hashed_gumbel, observation_key
from sb3_trustcomm.comm.view import CommView
from sb3_trustcomm.policies.configs import CommNetConfig, TrustCommRobustConfig
from sb3_trustcomm.policies.networks import CommObs, CommOutput, Encoded, LogitsFn, TrustCommNetwork, Verified

__all__ = ["DROPOUT_SALT", "TrustCommRobustNetwork", "consistency_bound", "dropout_mask", "sender_ablation_actions"]

DROPOUT_SALT = 11
"""Salt of the hashed noise that draws the dropped senders (distinct from the scheduler's and AME's streams)."""


def consistency_bound(received: Tensor, predicted: Tensor, radius: float) -> Tensor:
    """Project ``received`` ``(B, N, D)`` onto ``[predicted - radius, predicted + radius]`` element-wise (the
    prediction is detached: the bound never trains the ToM predictor). Identity inside the band (gradient 1),
    the band's edge outside (gradient 0)."""
    p = predicted.detach().to(received.dtype)
    return torch.minimum(torch.maximum(received, p - radius), p + radius)


def dropout_mask(h: Tensor, p: float) -> Tensor:
    """``(B, N)`` bool, each sender dropped with probability ``p``, a deterministic function of ``h`` (the encoded
    observations): the same observation drops the same senders in every pass."""
    if p <= 0.0:
        return torch.zeros(h.shape[:2], dtype=torch.bool, device=h.device)
    gumbel = hashed_gumbel(observation_key([h]), (h.shape[1],), salt=DROPOUT_SALT).to(h.device)
    uniform = torch.exp(-torch.exp(-gumbel))  # Gumbel CDF: uniform in (0, 1)
    return uniform < p


def sender_ablation_actions(
    net: TrustCommNetwork, obs: CommObs, enc: Encoded, sent: Tensor, action_logits: LogitsFn
) -> tuple[Tensor, Tensor, CommOutput]:
    """The sender-ablation rule (module docstring): ``(actions (B, N) long, fallback (B, N) bool, the full pass)``.

    A sender is ablated by making its message invalid (NaN), which sanitation turns into a block, exactly as a sender
    TrustNet rejects; so the ablated passes are the network's own passes on other inputs, no second code path. The
    ``N`` single-sender ablations and the all-blocked pass run as one pass over ``N + 1`` stacked copies of the batch
    (every stage of the pass is row-wise), so a greedy step costs two communication passes, not ``N + 2``.
    ``fallback[b, i]``: some single sender other than ``i`` changes ``i``'s greedy action; those receivers take the
    all-blocked pass's action."""
    b, n = sent.shape[:2]
    full = net.communicate(obs, enc, sent)
    greedy = action_logits(full.latent_pi).argmax(dim=-1)  # (B, N)
    ablate = torch.eye(n, dtype=torch.bool, device=sent.device)  # variant j blocks sender j ...
    ablate = torch.cat([ablate, torch.ones_like(ablate[:1])])  # ... and the last one every sender: (N + 1, N)
    variants = torch.where(ablate[:, None, :, None], torch.full_like(sent, float("nan")), sent)  # (N + 1, B, N, D)

    def tile(x: Tensor | None) -> Tensor | None:
        return None if x is None else x.repeat(n + 1, *([1] * (x.dim() - 1)))

    tiled = net.communicate(CommObs(*map(tile, obs)), Encoded(*map(tile, enc)), variants.flatten(0, 1))
    acts = action_logits(tiled.latent_pi).argmax(dim=-1).view(n + 1, b, n)  # (N + 1, B, N)
    changed = (acts[:n] != greedy) & ~torch.eye(n, dtype=torch.bool, device=sent.device)[:, None, :]  # not i's own
    fallback = changed.any(dim=0)
    return torch.where(fallback, acts[n], greedy), fallback, full


class TrustCommRobustNetwork(TrustCommNetwork):
    """TrustComm + the ToM consistency bound + message dropout in training (see the module docstring).

    The same modules and ``state_dict`` keys as :class:`TrustCommNetwork`; the bound and the dropout change the
    trust and gate stages only.
    """

    config_class: ClassVar[type[CommNetConfig]] = TrustCommRobustConfig
    config: TrustCommRobustConfig

    def __init__(self, n_agents: int, obs_dim: int, pose_dim: int, **config: Any) -> None:
        super().__init__(n_agents, obs_dim, pose_dim, **config)
        #: set by :class:`~sb3_trustcomm.policies.policies.TrustCommRobustPolicy` around its training passes
        self.dropout_active = False

    @property
    def tom_radius(self) -> float:
        """``r`` of the consistency bound; settable (a new config is validated and stored)."""
        return self.config.tom_radius

    @tom_radius.setter
    def tom_radius(self, value: float) -> None:
        self.config = dataclasses.replace(self.config, tom_radius=value)

    def bound(self, received: Tensor, enc: Encoded) -> Tensor:
        """What a receiver believes of each sanitised message: :func:`consistency_bound` around ``m_ToM``."""
        assert enc.predicted is not None
        return consistency_bound(received, enc.predicted, self.config.tom_radius)

    def trust_scores(self, received: Tensor, valid: Tensor, enc: Encoded) -> Tensor | None:
        """TrustNet on the bounded message (0 for an invalid one)."""
        return super().trust_scores(self.bound(received, enc), valid, enc)

    def gate(
        self, received: Tensor, valid: Tensor, trust: Tensor | None, enc: Encoded, gate: str, temperature: float
    ) -> Verified:
        """Eq. 3 on the bounded messages; in a training pass the dropped senders are blocked too."""
        if self.dropout_active:
            valid = valid & ~dropout_mask(enc.h, self.config.message_dropout)
        return super().gate(self.bound(received, enc), valid, trust, enc, gate, temperature)

    def view(self, obs: CommObs, enc: Encoded, action_logits: LogitsFn) -> CommView:
        """TrustComm's view, with ``trust_logits`` on the bounded message (as the policy scores it) and the radius."""
        base = super().view(obs, enc, action_logits)
        assert base.predicted is not None
        predicted, radius = base.predicted, self.config.tom_radius

        def trust_logits(messages: Tensor) -> Tensor:
            return self.trust_net.logits(consistency_bound(sanitize_messages(messages)[0], predicted, radius), predicted)

        return dataclasses.replace(base, trust_logits=trust_logits, tom_radius=radius)
