"""Properties of the communication modules (sb3_trustcomm.comm), one block per box of Fig. 2/3."""

from __future__ import annotations

import math

import pytest
import torch

from sb3_trustcomm.comm import (
    GatedMeanComm,
    GraphAttention,
    HardAttentionScheduler,
    MessageHead,
    ObservationEncoder,
    Reconstructor,
    ToMPredictor,
    TrustNet,
    apply_trust_gate,
    hashed_gumbel,
    observation_key,
    sanitize_messages,
    straight_through_gumbel,
)

B, N, D, H, OBS, P, HIST = 5, 4, 6, 16, 40, 4, 8


def comm_mask(b: int = B, n: int = N, p: float = 0.6, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    mask = (torch.rand(b, n, n, generator=g) < p).float()
    return mask * (1.0 - torch.eye(n))


# -- encoder / message head ------------------------------------------------------------------------------------------
def test_encoder_and_message_head_shapes_and_range() -> None:
    enc, head = ObservationEncoder(OBS, P, H), MessageHead(H, D)
    h = enc(torch.randn(B, N, OBS), torch.randn(B, N, P))
    m = head(h)
    assert h.shape == (B, N, H) and m.shape == (B, N, D)
    assert (m.abs() < 1).all()


def test_unknown_activation_is_rejected() -> None:
    with pytest.raises(ValueError, match="unknown activation 'swish'"):
        ObservationEncoder(OBS, P, H, activation="swish")


# -- sanitation ------------------------------------------------------------------------------------------------------
def test_sanitize_nan_inf_huge() -> None:
    m = torch.zeros(1, 5, 3)
    m[0, 0] = torch.tensor([0.5, -0.25, 1.0])  # valid, boundary included
    m[0, 1, 1] = float("nan")
    m[0, 2, 0] = float("inf")
    m[0, 3, 2] = float("-inf")
    m[0, 4] = torch.tensor([1e6, -3.0, 0.1])
    clean, valid = sanitize_messages(m)
    assert valid.tolist() == [[True, False, False, False, False]]
    assert torch.isfinite(clean).all() and (clean.abs() <= 1).all()
    assert torch.equal(clean[0, 0], m[0, 0])
    assert clean[0, 1].tolist() == [0.0, 0.0, 0.0]  # NaN -> 0
    assert clean[0, 2, 0] == 1.0 and clean[0, 3, 2] == -1.0
    assert clean[0, 4].tolist() == pytest.approx([1.0, -1.0, 0.1])


# -- ToM -------------------------------------------------------------------------------------------------------------
def test_tom_shape_range_and_weight_sharing() -> None:
    tom = ToMPredictor(P, D, hidden_dim=12)
    hist = torch.rand(B, N, HIST, P) * 2 - 1
    pred = tom(hist)
    assert pred.shape == (B, N, D) and (pred.abs() < 1).all()
    # shared across partners: permuting agents permutes predictions
    perm = torch.tensor([2, 0, 3, 1])
    assert torch.allclose(tom(hist[:, perm]), pred[:, perm], atol=1e-6)


def test_tom_unrolled_cells_are_nn_lstm_in_value_and_gradient() -> None:
    """The autograd path unrolls ``torch.lstm_cell`` for speed; it is ``nn.LSTM`` on the same weights (outputs and
    every parameter's gradient), and the no-grad path is ``nn.LSTM`` itself."""
    torch.manual_seed(0)
    tom = ToMPredictor(P, D, hidden_dim=12)
    hist = torch.rand(B, N, HIST, P) * 2 - 1

    def reference(x):
        _, (h, _) = tom.lstm(x.reshape(B * N, HIST, P))
        return torch.tanh(tom.fc(h[-1])).reshape(B, N, -1)

    grads = []
    for fn in (tom, reference):
        tom.zero_grad()
        out = fn(hist)
        (out * torch.linspace(-1, 1, out.numel()).reshape(out.shape)).sum().backward()
        grads.append((out.detach(), [p.grad.clone() for p in tom.parameters()]))
    (ours, g_ours), (ref, g_ref) = grads
    assert torch.allclose(ours, ref, atol=1e-6)
    for a, b in zip(g_ours, g_ref, strict=True):
        assert torch.allclose(a, b, atol=1e-5, rtol=1e-4)
    with torch.no_grad():
        assert torch.allclose(tom(hist), ref, atol=1e-6)


# -- TrustNet --------------------------------------------------------------------------------------------------------
def test_trustnet_range_and_initial_trust() -> None:
    net = TrustNet(D, 16, init_trust=0.9)
    eta = net(torch.rand(B, N, D) * 2 - 1, torch.rand(B, N, D) * 2 - 1)
    assert eta.shape == (B, N)
    assert torch.allclose(eta, torch.full_like(eta, 0.9), atol=0.01)  # untrained: about init_trust
    net2 = TrustNet(D, 16)
    eta2 = net2(torch.randn(B, N, D) * 10, torch.randn(B, N, D))
    assert ((eta2 >= 0) & (eta2 <= 1)).all()
    with pytest.raises(ValueError, match="init_trust"):
        TrustNet(D, init_trust=1.0)


# -- reconstruction and eq. 3 ----------------------------------------------------------------------------------------
def test_reconstructor_shape_and_receiver_dependence() -> None:
    rec = Reconstructor(D, H, 20)
    pred, h = torch.rand(B, N, D), torch.randn(B, N, H)
    out = rec(pred, h)
    assert out.shape == (B, N, N, D) and (out.abs() < 1).all()
    assert not torch.allclose(out[:, 0], out[:, 1])  # conditioned on the receiver


def test_trust_gate_replaces_exactly_low_trust_and_invalid() -> None:
    messages = torch.rand(2, N, D) * 0.5  # in [0, 0.5)
    reconstructed = -torch.rand(2, N, N, D) - 0.5  # in (-1.5, -0.5]: distinguishable
    trust = torch.tensor([[0.9, 0.2, 0.5, 0.49], [0.1, 0.95, 0.8, 0.7]])
    valid = torch.tensor([[True, True, True, True], [True, True, False, True]])
    received, blocked = apply_trust_gate(messages, trust, reconstructed, eta_trust=0.5, valid=valid)
    expected_blocked = torch.tensor([[False, True, False, True], [True, False, True, False]])
    assert torch.equal(blocked, expected_blocked)
    assert received.shape == (2, N, N, D)
    for b in range(2):
        for i in range(N):
            for j in range(N):
                want = reconstructed[b, i, j] if expected_blocked[b, j] else messages[b, j]
                assert torch.equal(received[b, i, j], want)


def test_trust_gate_thresholds_zero_and_one() -> None:
    messages, trust = torch.rand(2, N, D), torch.rand(2, N) * 0.98 + 0.01
    rec = torch.rand(2, N, N, D)
    assert not apply_trust_gate(messages, trust, rec, 0.0)[1].any()
    assert apply_trust_gate(messages, trust, rec, 1.0)[1].all()


# -- scheduler -------------------------------------------------------------------------------------------------------
def _sched_inputs(seed: int = 0) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(B, N, OBS, generator=g)
    return torch.randn(B, N, H, generator=g), torch.rand(B, N, D, generator=g) * 2 - 1, comm_mask(seed=seed), obs


@pytest.mark.parametrize("noise", ["obs_hash", "none"])
def test_scheduler_adjacency_subset_of_comm_mask(noise: str) -> None:
    sched = HardAttentionScheduler(H, D, 16, gumbel_noise=noise)
    h, m, mask, obs = _sched_inputs()
    adj = sched(h, m, mask, observation_key([obs]))
    assert adj.shape == (B, N, N)
    assert set(adj.detach().unique().tolist()) <= {0.0, 1.0}
    assert (adj <= mask).all()
    # pair-level (per-receiver) messages are accepted too
    adj_pairs = sched(h, m.unsqueeze(1).expand(B, N, N, D), mask, observation_key([obs]))
    assert torch.equal(adj_pairs, adj)


def test_scheduler_deterministic_and_mode_independent() -> None:
    sched = HardAttentionScheduler(H, D, 16, tau=0.7)
    h, m, mask, obs = _sched_inputs()
    key = observation_key([obs])
    sched.eval()
    with torch.no_grad():
        a1, a2 = sched(h, m, mask, key), sched(h, m, mask, observation_key([obs.clone()]))
    sched.train()
    a3 = sched(h, m, mask, key)
    assert torch.equal(a1, a2) and torch.equal(a1, a3.detach())
    with pytest.raises(ValueError, match="observation key"):
        sched(h, m, mask, None)


def test_observation_key_is_per_sample_and_batch_invariant() -> None:
    obs = torch.randn(8, N, OBS)
    key = observation_key([obs])
    rows = torch.cat([observation_key([obs[i : i + 1]]) for i in range(8)])
    assert torch.equal(key, rows)  # minibatch composition does not change a sample's noise
    assert len(set(key.tolist())) == 8
    obs2 = obs.clone()
    obs2[3, 1, 7] += 1e-6
    assert (observation_key([obs2]) != key).tolist() == [i == 3 for i in range(8)]


def test_hashed_gumbel_statistics() -> None:
    noise = hashed_gumbel(observation_key([torch.randn(512, 10)]), (N, N, 2))
    assert noise.shape == (512, N, N, 2) and torch.isfinite(noise).all()
    assert noise.mean().item() == pytest.approx(0.5772, abs=0.03)  # Euler-Mascheroni
    assert noise.var().item() == pytest.approx(math.pi**2 / 6, rel=0.1)
    assert not torch.equal(noise, hashed_gumbel(observation_key([torch.randn(512, 10)]), (N, N, 2)))


def test_straight_through_gradient_reaches_scheduler() -> None:
    logits = torch.randn(3, 2, requires_grad=True)
    y = straight_through_gumbel(logits, tau=0.5)
    assert torch.equal(y.detach().sum(-1), torch.ones(3))
    (y[:, 1] * torch.tensor([1.0, 2.0, 3.0])).sum().backward()
    assert logits.grad is not None and logits.grad.abs().sum() > 0

    sched = HardAttentionScheduler(H, D, 16)
    h, m, mask, obs = _sched_inputs()
    m.requires_grad_(True)
    sched(h, m, mask, observation_key([obs])).sum().backward()
    grads = [p.grad for p in sched.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    assert sum(g.abs().sum() for g in grads) > 0 and m.grad is not None and m.grad.abs().sum() > 0


def test_scheduler_validates_options() -> None:
    with pytest.raises(ValueError, match="gumbel_noise"):
        HardAttentionScheduler(H, D, gumbel_noise="random")
    with pytest.raises(ValueError, match="tau"):
        HardAttentionScheduler(H, D, tau=0.0)


# -- GAT -------------------------------------------------------------------------------------------------------------
def test_gat_empty_rows_are_zero_and_masked_neighbours_get_no_attention() -> None:
    gat = GraphAttention(H, 8, n_heads=3, concat=True)
    x = torch.randn(B, N, H, requires_grad=True)
    adj = comm_mask()
    adj[:, 0] = 0.0  # agent 0 hears nobody
    out, att = gat(x, adj, return_attention=True)
    assert out.shape == (B, N, 24) and att.shape == (B, N, N, 3)
    assert torch.isfinite(out).all()
    assert torch.equal(out[:, 0], torch.zeros(B, 24))
    assert torch.equal(att[adj == 0], torch.zeros_like(att[adj == 0]))
    has_edge = adj.sum(-1) > 0
    assert torch.allclose(att.sum(2)[has_edge], torch.ones_like(att.sum(2)[has_edge]))
    out.sum().backward()
    assert x.grad is not None and torch.isfinite(x.grad).all()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in gat.parameters())


def test_gat_masked_neighbour_features_do_not_matter() -> None:
    gat = GraphAttention(H, 8, n_heads=2, concat=False, self_loop=True)
    x, adj = torch.randn(B, N, H), comm_mask()
    out = gat(x, adj)
    assert out.shape == (B, N, 8)
    # changing agent 3's features only changes rows that hear 3 (and 3 itself through its self-loop)
    x2 = x.clone()
    x2[:, 3] += 5.0
    changed = (gat(x2, adj) - out).abs().amax(-1) > 1e-6
    expected = adj[:, :, 3] > 0
    expected[:, 3] = True
    assert torch.equal(changed, expected)


def test_gat_self_loop_isolated_row_and_pair_level_senders() -> None:
    gat = GraphAttention(H, 8, n_heads=2, concat=True, self_loop=True, sender_dim=D)
    x, senders, own = torch.randn(B, N, H), torch.rand(B, N, D), torch.rand(B, N, D)
    adj = torch.zeros(B, N, N)
    out = gat(x, adj, senders=senders, self_sender=own)
    # isolated with a self-loop: attention 1 on itself -> own projected message + bias
    expected = gat.w_send(own) + gat.bias
    assert torch.allclose(out, expected, atol=1e-6)
    # pair-level senders equal to a broadcast of node-level ones give the same result
    adj = comm_mask()
    node = gat(x, adj, senders=senders, self_sender=own)
    pair = gat(x, adj, senders=senders.unsqueeze(1).expand(B, N, N, D), self_sender=own)
    assert torch.allclose(node, pair, atol=1e-6)


def test_gat_factored_pair_level_senders_equal_the_projected_pairs_in_value_and_gradient() -> None:
    """Pair-level senders are never projected one by one (for speed); scores and output equal the definition on
    ``W_s s_ij`` (``e_ij = LeakyReLU(a_r . W_r x_i + a_s . W_s s_ij)``, ``out_i = sum_j alpha_ij W_s s_ij``), and so
    do the gradients of every parameter and input."""
    import torch.nn.functional as F

    gat = GraphAttention(H, 8, n_heads=3, concat=True, self_loop=True, sender_dim=D)
    x = torch.randn(B, N, H, requires_grad=True)
    senders = torch.randn(B, N, N, D, requires_grad=True)
    own = torch.randn(B, N, D, requires_grad=True)
    adj = comm_mask()
    ours = gat(x, adj, senders=senders, self_sender=own)

    def project(lin, z):
        return lin(z).reshape(*z.shape[:-1], 3, 8)

    q, v, v_self = project(gat.w_recv, x), project(gat.w_send, senders), project(gat.w_send, own)
    recv = (q * gat.a_recv).sum(-1)  # (B, N, h)
    scores = torch.cat([recv[:, :, None] + (v * gat.a_send).sum(-1), (recv + (v_self * gat.a_send).sum(-1))[:, :, None]], 2)
    weights = torch.cat([adj, torch.ones(B, N, 1)], dim=2)
    scores = F.leaky_relu(scores, gat.negative_slope).masked_fill(~(weights > 0)[..., None], float("-inf"))
    alpha = F.softmax(scores, dim=2) * weights[..., None]
    ref = (alpha[:, :, :N, :, None] * v).sum(2) + alpha[:, :, N, :, None] * v_self
    ref = ref.reshape(B, N, -1) + gat.bias
    assert torch.allclose(ours, ref, atol=1e-5)
    w = torch.randn_like(ref)
    inputs = (x, senders, own, *gat.parameters())
    for a, b in zip(torch.autograd.grad((ours * w).sum(), inputs), torch.autograd.grad((ref * w).sum(), inputs), strict=True):
        assert torch.allclose(a, b, atol=1e-5)


def test_gat_passes_straight_through_gradient_to_adjacency() -> None:
    gat = GraphAttention(H, 8)
    logits = torch.randn(B, N, N, 2, requires_grad=True)
    adj = straight_through_gumbel(logits)[..., 1] * comm_mask(p=1.0)
    gat(torch.randn(B, N, H), adj).pow(2).sum().backward()
    assert logits.grad is not None and logits.grad.abs().sum() > 0


def _marginal_pair(seed: int = 0) -> tuple[GraphAttention, GraphAttention]:
    """Two GAT layers with the same weights, ``adj_gradient="masked"`` and ``"marginal"`` (MAGIC's round 1)."""
    torch.manual_seed(seed)
    masked = GraphAttention(H, 8, n_heads=3, concat=True, self_loop=True, sender_dim=D)
    marginal = GraphAttention(H, 8, n_heads=3, concat=True, self_loop=True, sender_dim=D, adj_gradient="marginal")
    marginal.load_state_dict(masked.state_dict())
    return masked, marginal


def _st_adjacency(seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """(leaf logits, straight-through adjacency within comm_mask)."""
    logits = torch.randn(B, N, N, 2, generator=torch.Generator().manual_seed(seed), requires_grad=True)
    return logits, straight_through_gumbel(logits)[..., 1] * comm_mask(p=0.8, seed=seed)


@pytest.mark.parametrize("pair_level", [False, True])
def test_gat_marginal_gradient_has_the_masked_forward_and_the_same_gradients_but_on_the_adjacency(pair_level) -> None:
    """Forward values are bit-identical; every gradient except the adjacency's is the masked one (same scores path);
    in eval mode the gradients are the masked ones."""
    masked, marginal = _marginal_pair()
    x = torch.randn(B, N, H, requires_grad=True)
    senders = torch.randn(*((B, N, N, D) if pair_level else (B, N, D)), requires_grad=True)
    own = torch.randn(B, N, D, requires_grad=True)
    logits, adj = _st_adjacency()
    w = torch.randn(B, N, 24)
    outs, grads = [], []
    for gat in (masked, marginal):
        out, att = gat(x, adj, senders=senders, self_sender=own, return_attention=True)
        outs.append((out, att))
        grads.append(torch.autograd.grad((out * w).sum(), (x, senders, own, logits, *gat.parameters()), retain_graph=True))
    assert torch.equal(outs[0][0], outs[1][0]) and torch.equal(outs[0][1], outs[1][1])
    for i, (a, b) in enumerate(zip(*grads, strict=True)):
        if i == 3:  # the scheduler's logits: the only gradient that differs
            assert not torch.allclose(a, b, atol=1e-4)
        else:
            assert torch.allclose(a, b, atol=1e-6), i
    marginal.eval()
    out = marginal(x, adj, senders=senders, self_sender=own)
    assert torch.equal(torch.autograd.grad((out * w).sum(), logits)[0], grads[0][3])


def test_gat_marginal_gradient_reaches_closed_edges_with_the_effect_of_opening_them() -> None:
    """On a closed in-range edge ``d (w . out) / d G_ij`` is 0 with the masked gradient and, with the marginal one,
    exactly the change of ``w . out`` when the edge is opened (the secant); on an open edge it is the derivative of the
    renormalised attention ``G p / sum G p``."""
    import torch.nn.functional as F

    masked, marginal = _marginal_pair(seed=1)
    x, senders, own = torch.randn(B, N, H), torch.randn(B, N, D), torch.randn(B, N, D)
    mask = comm_mask(p=1.0)
    hard = (torch.rand(B, N, N, generator=torch.Generator().manual_seed(2)) < 0.5).float() * mask
    w = torch.randn(B, N, 24)
    grad = {}
    for name, gat in (("masked", masked), ("marginal", marginal)):
        adj = hard.clone().requires_grad_(True)
        (gat(x, adj, senders=senders, self_sender=own) * w).sum().backward()
        grad[name] = adj.grad
    closed = (hard == 0) & (mask > 0)
    assert closed.sum() > 5 and (hard > 0).sum() > 5
    assert torch.equal(grad["masked"][closed], torch.zeros(int(closed.sum())))
    assert (grad["marginal"][closed].abs() > 1e-6).float().mean() > 0.9  # closed edges receive gradient
    with torch.no_grad():
        base = (marginal(x, hard, senders=senders, self_sender=own) * w).sum()
        for b, i, j in closed.nonzero().tolist():
            opened = hard.clone()
            opened[b, i, j] = 1.0
            secant = (marginal(x, opened, senders=senders, self_sender=own) * w).sum() - base
            assert grad["marginal"][b, i, j].item() == pytest.approx(secant.item(), rel=1e-4, abs=1e-5)

    # open edges: the tangent of the renormalised attention, by autograd on an explicit reference
    gat = marginal
    adj = hard.clone().requires_grad_(True)
    q, v = gat._project(gat.w_recv, x), gat._project(gat.w_send, senders)
    v_self = gat._project(gat.w_send, own)
    recv = (q * gat.a_recv).sum(-1)
    scores = torch.cat(
        [recv[:, :, None] + (v * gat.a_send).sum(-1)[:, None], (recv + (v_self * gat.a_send).sum(-1))[:, :, None]], 2
    )
    p = F.softmax(F.leaky_relu(scores, gat.negative_slope), dim=2)  # over every sender
    weights = torch.cat([adj, torch.ones(B, N, 1)], dim=2)[..., None]
    alpha = weights * p / (weights * p).sum(2, keepdim=True)
    ref = ((alpha[:, :, :N, :, None] * v[:, None]).sum(2) + alpha[:, :, N, :, None] * v_self).reshape(B, N, -1) + gat.bias
    (ref * w).sum().backward()
    is_open = hard > 0
    assert torch.allclose(grad["marginal"][is_open], adj.grad[is_open], atol=1e-5)


def test_gat_marginal_gradient_is_finite_and_silent_for_a_closed_extreme_sender() -> None:
    """A closed sender with an extreme message (an attacker's): outputs equal the masked ones, it moves nothing, and
    every gradient stays finite."""
    masked, marginal = _marginal_pair(seed=3)
    x, own = torch.randn(B, N, H), torch.randn(B, N, D)
    senders = torch.randn(B, N, N, D)
    senders[:, :, 0] = 1e30  # what every receiver gets from sender 0
    _, adj = _st_adjacency(seed=4)
    adj = adj * (1.0 - torch.eye(N)[0]).view(1, 1, N)  # nobody schedules sender 0
    out = marginal(x, adj, senders=senders, self_sender=own)
    assert torch.equal(out, masked(x, adj.detach(), senders=senders, self_sender=own)) and torch.isfinite(out).all()
    senders2 = senders.clone()
    senders2[:, :, 0] = -7.0
    assert torch.equal(out, marginal(x, adj, senders=senders2, self_sender=own))
    params = list(marginal.parameters())
    grads = torch.autograd.grad(out.sum(), params, allow_unused=True)
    assert all(g is None or torch.isfinite(g).all() for g in grads)


def test_gat_validates_adj_gradient() -> None:
    with pytest.raises(ValueError, match=r"adj_gradient.*'renorm'"):
        GraphAttention(H, 8, adj_gradient="renorm")


def test_edge_price_adds_the_gradient_of_a_softplus_prior_in_training_only() -> None:
    """``sched_cost``: forward unchanged; the logits get ``cost * mean_mask softplus(on - off)``'s gradient in training
    mode only (attacks differentiate through the scheduler in eval mode and must not see it)."""
    from sb3_trustcomm.comm.scheduler import edge_price

    h, m, mask, obs = _sched_inputs()
    key = observation_key([obs])
    plain, priced = HardAttentionScheduler(H, D, 16), HardAttentionScheduler(H, D, 16, cost=0.2)
    priced.load_state_dict(plain.state_dict())
    w = torch.randn(mask.shape)
    for training in (True, False):
        plain.train(training), priced.train(training)
        g_plain = torch.autograd.grad((plain(h, m, mask, key) * w).sum(), list(plain.parameters()))
        out = priced(h, m, mask, key)
        assert torch.equal(out, plain(h, m, mask, key))
        g_priced = torch.autograd.grad((out * w).sum(), list(priced.parameters()))
        logits = priced.logits(h, m)
        prior = 0.2 * (torch.nn.functional.softplus(logits[..., 1] - logits[..., 0]) * mask).sum() / mask.sum()
        g_prior = torch.autograd.grad(prior, list(priced.parameters()))
        for a, b, c in zip(g_plain, g_priced, g_prior, strict=True):
            assert torch.allclose(b, a + c if training else a, atol=1e-6)
    edges = torch.ones(2, 3, 3, requires_grad=True)
    log_odds = torch.zeros(2, 3, 3, requires_grad=True)
    edge_price(edges, log_odds, torch.ones(2, 3, 3), 0.5).sum().backward()
    assert torch.equal(edges.grad, torch.ones(2, 3, 3)) and torch.allclose(log_odds.grad, torch.full((2, 3, 3), 0.25 / 18))
    with pytest.raises(ValueError, match="cost"):
        HardAttentionScheduler(H, D, cost=-0.1)


# -- IC3Net ----------------------------------------------------------------------------------------------------------
def test_ic3net_gated_mean() -> None:
    comm = GatedMeanComm(H, D)
    h, m, mask = torch.randn(B, N, H), torch.rand(B, N, D), comm_mask()
    with torch.no_grad():
        comm.gate.weight.zero_()
        comm.gate.bias.fill_(5.0)  # everyone talks
    out, adj = comm(h, m, mask)
    assert out.shape == (B, N, H) and torch.equal(adj.detach(), mask)
    count = mask.sum(-1, keepdim=True).clamp_min(1)
    assert torch.allclose(out, h + comm.merge(mask @ m / count), atol=1e-6)
    with torch.no_grad():
        comm.gate.bias.fill_(-5.0)  # everyone silent -> mean of nothing = 0
    out, adj = comm(h, m, mask)
    assert adj.sum() == 0 and torch.allclose(out, h + comm.merge.bias, atol=1e-6)


def test_ic3net_gate_is_hard_with_gradient() -> None:
    comm = GatedMeanComm(H, D)
    h = torch.randn(B, N, H)
    g = comm.gates(h)
    assert set(g.detach().unique().tolist()) <= {0.0, 1.0}
    out, adj = comm(h, torch.rand(B, N, D), comm_mask(p=1.0))
    out.sum().backward()
    assert comm.gate.weight.grad is not None and comm.gate.weight.grad.abs().sum() > 0
    assert (adj <= comm_mask(p=1.0)).all()
