"""AME-style certified baseline (Sun et al., ICLR 2023, "Certifiably Robust Policy Learning against Adversarial
Multi-Agent Communication"), built from MAGIC's modules.

Message ablation: each receiver ``i`` reads only a subset of ``k`` (``ablate_k``) of the other agents' messages. The
subsets are the ``C(N - 1, k)`` k-subsets of the other agents (all of them while that is at most ``max_subsets``,
else ``max_subsets`` drawn once with a fixed seed), each intersected with what ``i`` can hear (``comm_mask``).

* **Training** (``forward``, ``evaluate_actions``): per row and receiver one subset, picked by a hash of the
  observation (no RNG state, so SB3's rollout and ``train()`` passes agree and PPO's first ratio is 1). This is
  AME's training on ablated message sets.
* **Acting greedily** (``predict(deterministic=True)``): the action of every agent is the majority vote over the
  ablated policies of *all* subsets (ties -> lowest action index).
* **Certificate**: let ``c1 >= c2`` be the top two vote counts of agent ``i`` and ``n_ij`` the number of subsets
  in which ``i`` hears ``j``. ``r`` attackers change at most ``Delta_i(r) = sum of the r largest n_ij`` votes, so
  the vote provably cannot change while ``2 Delta_i(r) < c1 - c2``. The certified radius of ``i`` is the largest
  such ``r`` (0 when even one attacker could flip it). Logged per step in ``policy.last_stats``
  (``ame_certified_radius``: mean over agents that hear someone; ``ame_certified_frac``: share of them certified
  against at least one attacker), hence in every evaluation JSON and table.

Soundness needs the action of ``i`` to depend on messages only through its subset: MAGIC's second GAT round would
pass on the round-1 outputs of neighbours (2-hop leakage), so the AME network keeps round 2 self-only (the
per-agent transform of the round-1 output); the scheduler's pair MLP reads ``(h_i, m_j)`` only, so the ablation
applied after it is sound. Cost: ``D`` communication passes per greedy step. Attacks see the mean over the ablated
policies' log-probabilities (a differentiable surrogate of the vote, :meth:`AMENetwork.victim_logits`).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import torch
from torch import Tensor

from sb3_trustcomm.comm.scheduler import hashed_gumbel, observation_key
from sb3_trustcomm.policies.configs import CommNetConfig, MagicConfig
from sb3_trustcomm.policies.networks import CommObs, CommOutput, Encoded, LogitsFn, MagicNetwork

__all__ = ["AMEConfig", "AMENetwork", "certified_radius"]


def _subset_masks(n_agents: int, k: int, max_subsets: int) -> Tensor:
    """``(D, N, N)`` float: ``[d, i, j] = 1`` when receiver ``i`` reads sender ``j`` in subset ``d``."""
    others = n_agents - 1
    k = min(k, others)
    if math.comb(others, k) <= max_subsets:
        combos = [list(c) for c in itertools.combinations(range(others), k)]
    else:
        g = torch.Generator().manual_seed(0)
        combos = [torch.randperm(others, generator=g)[:k].tolist() for _ in range(max_subsets)]
    masks = torch.zeros(len(combos), n_agents, n_agents)
    for d, slots in enumerate(combos):
        for i in range(n_agents):
            senders = [j for j in range(n_agents) if j != i]
            for s in slots:
                masks[d, i, senders[s]] = 1.0
    return masks


def certified_radius(votes: Tensor, heard: Tensor, n_actions: int) -> tuple[Tensor, Tensor]:
    """Majority vote and its certificate.

    :param votes: ``(B, N, D)`` long, each ablated policy's greedy action
    :param heard: ``(B, N, D, N)`` 0/1, ``[b, i, d, j]`` = receiver ``i`` hears ``j`` in subset ``d``
    :param n_actions: ``A``
    :return: voted actions ``(B, N)`` long (ties -> lowest index) and the certified radius ``(B, N)`` long: the
        largest number of attackers ``r`` with ``2 * (sum of the r largest per-sender subset counts) < c1 - c2``,
        capped at the number of senders ``i`` hears at all (more attackers than that cannot reach ``i``)
    """
    counts = torch.nn.functional.one_hot(votes, n_actions).sum(dim=2)  # (B, N, A)
    top = counts.topk(min(2, n_actions), dim=-1).values
    gap = top[..., 0] - (top[..., 1] if n_actions > 1 else torch.zeros_like(top[..., 0]))
    actions = counts.argmax(dim=-1)  # first maximum: lowest index on ties
    per_sender = heard.sum(dim=2)  # (B, N, N) n_ij
    delta = per_sender.sort(dim=-1, descending=True).values.cumsum(dim=-1)  # Delta(r) for r = 1..N
    ok = (2 * delta < gap.unsqueeze(-1)) & (per_sender.sort(dim=-1, descending=True).values > 0)
    # largest r such that Delta(1..r) all satisfy the bound (Delta is non-decreasing, so count the prefix)
    radius = ok.long().cumprod(dim=-1).sum(dim=-1)
    return actions, radius


@dataclass(frozen=True)
class AMEConfig(MagicConfig):
    """MAGIC's options plus the ablation's."""

    ablate_k: int = 1  # messages each receiver reads per ablated policy (N=4, k=1: 3 votes, unanimity certifies r=1)
    max_subsets: int = 64  # D: all C(N-1, k) subsets up to this many, else a fixed random sample of this size


class AMENetwork(MagicNetwork):
    """MAGIC's encoder, scheduler and GAT, reading ablated message subsets (see the module docstring)."""

    config_class: ClassVar[type[CommNetConfig]] = AMEConfig
    config: AMEConfig

    def __init__(self, n_agents: int, obs_dim: int, pose_dim: int, **config: Any) -> None:
        super().__init__(n_agents, obs_dim, pose_dim, **config)
        if n_agents < 2:
            raise ValueError(f"{type(self).__name__}: message ablation needs n_agents >= 2, got {n_agents}")
        k = self.config.ablate_k
        if k > n_agents - 1:
            raise ValueError(f"{type(self).__name__}: ablate_k={k} must be <= n_agents - 1 = {n_agents - 1}")
        self.register_buffer("subset_masks", _subset_masks(n_agents, k, self.config.max_subsets), persistent=False)

    @property
    def n_subsets(self) -> int:
        """``D``, the number of ablated policies in the vote."""
        return int(self.subset_masks.shape[0])

    def training_ablation(self, obs: CommObs) -> Tensor:
        """``(B, N, N)`` one subset per row and receiver, chosen by a hash of the observation."""
        key = observation_key([obs.obs, obs.pose])
        choice = hashed_gumbel(key, (self.n_agents, self.n_subsets), salt=7).argmax(dim=-1)  # (B, N)
        masks = self.subset_masks.to(obs.comm_mask.dtype)  # (D, N, N)
        rows = torch.arange(self.n_agents, device=choice.device)
        return masks[choice, rows.unsqueeze(0).expand_as(choice)]  # (B, N, N)

    def second_round_graph(self, obs: CommObs, adjacency: Tensor, blocked: Tensor | None) -> Tensor:
        """Round 2 is self-only: no 2-hop leakage of messages outside a receiver's subset."""
        return torch.zeros_like(adjacency)

    def communicate(
        self, obs: CommObs, enc: Encoded, sent: Tensor | None, gate: str = "hard", temperature: float = 0.05
    ) -> CommOutput:
        """One ablated pass (training): each receiver reads its hashed subset."""
        return self.ablated(obs, enc, sent, self.training_ablation(obs))

    def ablated(self, obs: CommObs, enc: Encoded, sent: Tensor | None, mask: Tensor) -> CommOutput:
        """MAGIC's pass with ``comm_mask * mask`` (``mask`` ``(B, N, N)`` or ``(N, N)``)."""
        return super().communicate(obs._replace(comm_mask=obs.comm_mask * mask), enc, sent)

    def victim_logits(
        self, obs: CommObs, enc: Encoded, messages: Tensor, action_logits: LogitsFn, gate: str = "hard",
        temperature: float = 0.05,
    ) -> Tensor:  # fmt: skip
        """What attacks differentiate: the mean over the ``D`` ablated policies' log-probabilities ``(B, N, A)``."""
        if gate not in self.gate_modes:
            raise ValueError(f"{type(self).__name__} has no trust gate: gate must be one of {self.gate_modes}, got {gate!r}")
        masks = self.subset_masks.to(obs.comm_mask.dtype)
        logp = [torch.log_softmax(action_logits(self.ablated(obs, enc, messages, m).latent_pi), -1) for m in masks]
        return torch.stack(logp).mean(dim=0)

    def vote(self, obs: CommObs, enc: Encoded, sent: Tensor, action_logits: LogitsFn) -> tuple[Tensor, Tensor, CommOutput]:
        """Majority vote over all ablated policies: ``(actions (B, N), certified radius (B, N), one pass's output)``."""
        masks = self.subset_masks.to(obs.comm_mask.dtype)
        outs = [self.ablated(obs, enc, sent, m) for m in masks]
        votes = torch.stack([action_logits(o.latent_pi).argmax(dim=-1) for o in outs], dim=-1)  # (B, N, D)
        heard = (obs.comm_mask.unsqueeze(1) * masks.unsqueeze(0)).transpose(1, 2)  # (B, N, D, N)
        n_actions = int(action_logits(outs[0].latent_pi).shape[-1])
        actions, radius = certified_radius(votes, heard, n_actions)
        return actions, radius, outs[0]
