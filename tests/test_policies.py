"""The four SB3 communication policies: contract, robustness to attacker messages, determinism, save/load."""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3 import PPO

from sb3_trustcomm.envs.toy import CommRelayEnv
from sb3_trustcomm.policies import IC3NetPolicy, MagicPolicy, NoCommPolicy, TrustCommPolicy, TrustCommRobustPolicy

N, OBS, HIST, A = 4, 40, 8, 7
ALL = [TrustCommPolicy, MagicPolicy, IC3NetPolicy, NoCommPolicy, TrustCommRobustPolicy]
COMM = [TrustCommPolicy, MagicPolicy, IC3NetPolicy, TrustCommRobustPolicy]
SMALL = {"hidden_dim": 16, "msg_dim": 4, "latent_dim": 16, "critic_dim": 16}


def obs_space(n: int = N, drop: str | None = None) -> spaces.Dict:
    d = {
        "obs": spaces.Box(-1, 1, (n, OBS), np.float32),
        "pose": spaces.Box(-1, 1, (n, 4), np.float32),
        "pose_history": spaces.Box(-1, 1, (n, HIST, 4), np.float32),
        "comm_mask": spaces.Box(0, 1, (n, n), np.float32),
        "alive": spaces.Box(0, 1, (n,), np.float32),
        "attacker": spaces.Box(0, 1, (n,), np.float32),
    }
    if drop:
        del d[drop]
    return spaces.Dict(d)


def make_policy(cls: type, **kwargs: Any) -> Any:
    return cls(obs_space(), spaces.MultiDiscrete([A] * N), lambda _: 1e-3, **{**SMALL, **kwargs})


def random_obs(b: int = 6, seed: int = 0, attacker: int | None = 1) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    alive = torch.ones(b, N)
    alive[0, 3] = 0.0
    comm = (torch.rand(b, N, N, generator=g) < 0.8).float() * (1 - torch.eye(N))
    comm = comm * alive[:, :, None] * alive[:, None, :]
    att = torch.zeros(b, N)
    if attacker is not None:
        att[:, attacker] = 1.0
    return {
        "obs": torch.rand(b, N, OBS, generator=g) * 2 - 1,
        "pose": torch.rand(b, N, 4, generator=g) * 2 - 1,
        "pose_history": torch.rand(b, N, HIST, 4, generator=g) * 2 - 1,
        "comm_mask": comm,
        "alive": alive,
        "attacker": att,
    }


class ConstantAttack:
    """Test attack: every row (attacker or not) set to ``value``; records what it was called with."""

    def __init__(self, value: float | torch.Tensor, shape: tuple[int, ...] | None = None) -> None:
        self.value, self.shape, self.calls = value, shape, 0

    def perturb(self, messages, attacker_mask, victim_logits_fn, comm_mask):  # type: ignore[no-untyped-def]
        self.calls += 1
        assert attacker_mask.dtype == torch.bool and comm_mask.shape[-1] == messages.shape[1]
        shape = self.shape or messages.shape
        return torch.full(shape, float("nan")) if self.value == "nan" else torch.full(shape, float(self.value))


class GradientProbeAttack:
    """Test attack that differentiates the victims' logits w.r.t. the messages (like PGD does)."""

    def __init__(self) -> None:
        self.grad_norm: float | None = None

    def perturb(self, messages, attacker_mask, victim_logits_fn, comm_mask):  # type: ignore[no-untyped-def]
        with torch.enable_grad():
            m = messages.detach().clone().requires_grad_(True)
            logits = victim_logits_fn(m)
            assert logits.shape == (*messages.shape[:2], A)
            (grad,) = torch.autograd.grad(logits.logsumexp(-1).sum() - logits[..., 0].sum(), m)
        self.grad_norm = float(grad.abs().sum())
        return (messages + 0.1 * grad.sign()).clamp(-1, 1).detach()


# -- construction and validation -------------------------------------------------------------------------------------
@pytest.mark.parametrize("cls", ALL)
def test_forward_shapes_and_finite(cls: type) -> None:
    policy = make_policy(cls)
    obs = random_obs()
    actions, values, log_prob = policy(obs)
    assert actions.shape == (6, N) and values.shape == (6, 1) and log_prob.shape == (6,)
    assert torch.isfinite(values).all() and torch.isfinite(log_prob).all()
    assert policy.action_logits(obs).shape == (6, N, A)
    assert isinstance(policy.last_stats, dict)


def test_space_validation_names_the_problem() -> None:
    with pytest.raises(ValueError, match=r"missing key.*'pose_history'"):
        TrustCommPolicy(obs_space(drop="pose_history"), spaces.MultiDiscrete([A] * N), lambda _: 1e-3)
    with pytest.raises(ValueError, match="MultiDiscrete"):
        MagicPolicy(obs_space(), spaces.MultiDiscrete([A] * (N + 1)), lambda _: 1e-3)
    with pytest.raises(ValueError, match="Dict observation"):
        MagicPolicy(spaces.Box(0, 1, (3,)), spaces.MultiDiscrete([A] * N), lambda _: 1e-3)
    with pytest.raises(ValueError, match=r"unknown option.*'eta_trust'"):
        make_policy(MagicPolicy, eta_trust=0.3)
    with pytest.raises(ValueError, match="'hidden_dim' must be int"):
        make_policy(MagicPolicy, hidden_dim="big")


@pytest.mark.parametrize("value", [-0.1, 1.5, "high", True])
def test_eta_trust_is_validated(value: Any) -> None:
    with pytest.raises(ValueError, match="eta_trust"):
        make_policy(TrustCommPolicy, eta_trust=value)
    policy = make_policy(TrustCommPolicy)
    with pytest.raises(ValueError, match="eta_trust"):
        policy.eta_trust = value


def test_eta_trust_controls_blocking() -> None:
    policy = make_policy(TrustCommPolicy, eta_trust=0.0)
    obs = random_obs(attacker=None)
    policy(obs)
    assert policy.last_stats["blocked_frac"] == 0.0
    policy.eta_trust = 1.0
    policy(obs)
    assert policy.last_stats["blocked_frac"] == 1.0
    assert policy._get_constructor_parameters()["eta_trust"] == 1.0


def test_constructor_parameters_are_json() -> None:
    policy = make_policy(TrustCommPolicy, eta_trust=0.3, gumbel_noise="none")
    data = policy._get_constructor_parameters()
    comm = {f.name: data[f.name] for f in dataclasses.fields(TrustCommPolicy.network_class.config_class)}
    assert json.loads(json.dumps(comm)) == comm and comm["eta_trust"] == 0.3 and comm["gumbel_noise"] == "none"


@pytest.mark.parametrize("cls", ALL)
def test_trust_scores_and_eta_trust_accessors(cls: type) -> None:
    """One public accessor each: the evaluation reads ``trust_scores`` / ``eta_trust`` and nothing else."""
    policy = make_policy(cls)
    assert policy.trust_scores is None  # no forward yet
    policy.set_attack(ConstantAttack("nan") if cls is not NoCommPolicy else None)
    policy(random_obs())
    if issubclass(cls, TrustCommPolicy):
        out = policy.comm_forward(random_obs())
        assert policy.trust_scores.shape == (6, N) and torch.equal(policy.trust_scores, out.trust)
        assert not policy.trust_scores.requires_grad and (policy.trust_scores[:, 1] == 0).all()  # nan -> trust 0
        assert policy.eta_trust == 0.5
    else:
        assert policy.trust_scores is None and policy.eta_trust is None


# -- attacker messages -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("cls", COMM)
@pytest.mark.parametrize("value", ["nan", float("inf"), float("-inf"), 1e30, 0.5])
def test_any_attacker_message_gives_finite_actions(cls: type, value: Any) -> None:
    policy = make_policy(cls)
    attack = ConstantAttack(value)
    policy.set_attack(attack)
    obs = random_obs()
    actions, values, log_prob = policy(obs)
    assert attack.calls == 1
    assert torch.isfinite(policy.action_logits(obs)).all() and torch.isfinite(values).all()
    assert torch.isfinite(log_prob).all() and ((actions >= 0) & (actions < A)).all()
    stats = policy.last_stats
    assert stats["attacked_frac"] > 0
    if value != 0.5:
        assert stats["invalid_frac"] > 0
        if cls is TrustCommPolicy:  # invalid -> trust 0 -> always blocked
            comm = policy.last_comm
            assert (comm["trust"][:, 1] == 0).all() and comm["blocked"][:, 1].all()


def test_attack_changes_only_attacker_rows() -> None:
    policy = make_policy(MagicPolicy)
    obs = random_obs(attacker=2)
    out_clean = policy.comm_forward(obs)
    policy.set_attack(ConstantAttack(0.7))
    out = policy.comm_forward(obs)
    assert torch.equal(out.messages, out_clean.messages)
    assert torch.equal(out.sent[:, [0, 1, 3]], out.messages[:, [0, 1, 3]])
    assert torch.equal(out.sent[:, 2], torch.full_like(out.sent[:, 2], 0.7))


def test_wrong_shape_from_attack_is_a_clear_error() -> None:
    policy = make_policy(TrustCommPolicy)
    policy.set_attack(ConstantAttack(0.1, shape=(6, N, 3)))
    with pytest.raises(ValueError, match=r"shape \(6, 4, 3\), expected \(B, N, D\) = \(6, 4, 4\)"):
        policy(random_obs())
    with pytest.raises(TypeError, match="perturb"):
        policy.set_attack(object())


@pytest.mark.parametrize("cls", COMM)
def test_victim_logits_fn_is_differentiable_inside_no_grad_predict(cls: type) -> None:
    policy = make_policy(cls)
    probe = GradientProbeAttack()
    policy.set_attack(probe)
    obs = {k: v.numpy() for k, v in random_obs().items()}
    actions, _ = policy.predict(obs, deterministic=True)
    assert actions.shape == (6, N)
    assert probe.grad_norm is not None and probe.grad_norm > 0


def test_nocomm_ignores_attack() -> None:
    policy = make_policy(NoCommPolicy)
    attack = ConstantAttack("nan")
    policy.set_attack(attack)
    policy(random_obs())
    assert attack.calls == 0 and policy.attack is attack


def test_dead_agents_give_finite_logits() -> None:
    obs = random_obs()
    obs["alive"][:] = 0.0
    obs["obs"][:] = 0.0
    for cls in ALL:
        policy = make_policy(cls)
        assert torch.isfinite(policy.action_logits(obs)).all()
        assert torch.isfinite(policy.predict_values(obs)).all()


# -- aux losses ------------------------------------------------------------------------------------------------------
def test_aux_losses_are_computed_only_when_asked_and_reach_their_modules() -> None:
    policy = make_policy(TrustCommPolicy)
    obs, actions = random_obs(), torch.randint(0, A, (6, N)).float()
    _, _, _, aux = policy.evaluate_actions_with_aux(obs, actions, set())
    assert aux == {}
    _, _, _, aux = policy.evaluate_actions_with_aux(obs, actions, {"tom_kl", "trust_bce", "recon_mse"})
    assert set(aux) == {"tom_kl", "trust_bce", "recon_mse"}
    assert all(v.dim() == 0 and torch.isfinite(v) for v in aux.values())
    net = policy.mlp_extractor
    for name, module in (("tom_kl", net.tom), ("trust_bce", net.trust_net), ("recon_mse", net.reconstructor)):
        policy.zero_grad()
        aux[name].backward(retain_graph=True)
        assert sum(p.grad.abs().sum() for p in module.parameters() if p.grad is not None) > 0, name
    # the TrustNet side pass does not touch the action path
    policy.zero_grad()
    aux["trust_bce"].backward(retain_graph=True)
    assert all(p.grad is None or p.grad.abs().sum() == 0 for p in policy.action_net.parameters())
    assert all(p.grad is None or p.grad.abs().sum() == 0 for p in net.encoder.parameters())
    with pytest.raises(ValueError, match="unknown aux term"):
        policy.evaluate_actions_with_aux(obs, actions, {"tom"})
    magic = make_policy(MagicPolicy)
    assert magic.evaluate_actions_with_aux(obs, actions, {"tom_kl"})[3] == {}
    assert magic.supported_aux_terms == frozenset() and "trust_bce" in policy.supported_aux_terms


def test_policy_gradient_reaches_scheduler_through_straight_through() -> None:
    policy = make_policy(TrustCommPolicy)
    obs, actions = random_obs(), torch.randint(0, A, (6, N)).float()
    _, log_prob, _ = policy.evaluate_actions(obs, actions)
    log_prob.sum().backward()
    sched = policy.mlp_extractor.scheduler
    assert sum(p.grad.abs().sum() for p in sched.parameters() if p.grad is not None) > 0


# -- determinism -----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("cls", ALL)
def test_rollout_and_train_passes_agree(cls: type) -> None:
    """What PPO's first minibatch sees: log-probs from the eval/no_grad rollout pass (batch of n_envs) equal the
    ones recomputed in train mode on a differently composed batch."""
    policy = make_policy(cls)
    obs = random_obs(b=16, seed=3)
    policy.set_training_mode(False)
    with torch.no_grad():
        chunks = [policy({k: v[i : i + 4] for k, v in obs.items()}) for i in range(0, 16, 4)]
    actions = torch.cat([c[0] for c in chunks]).float()
    old_log_prob, old_values = torch.cat([c[2] for c in chunks]), torch.cat([c[1] for c in chunks])
    policy.set_training_mode(True)
    perm = torch.randperm(16)
    values, log_prob, _ = policy.evaluate_actions({k: v[perm] for k, v in obs.items()}, actions[perm])
    ratio = torch.exp(log_prob - old_log_prob[perm])
    assert torch.allclose(ratio, torch.ones_like(ratio), atol=1e-5, rtol=0)
    assert torch.allclose(values, old_values[perm], atol=1e-5)


@pytest.mark.parametrize("cls", [TrustCommPolicy, IC3NetPolicy])
def test_ppo_first_epoch_ratio_is_one(cls: type) -> None:
    """Real SB3 PPO on the toy env with lr=0: every minibatch ratio is 1 (approx_kl 0, no clipping)."""
    model = PPO(cls, CommRelayEnv(), n_steps=64, batch_size=16, n_epochs=1, learning_rate=0.0, policy_kwargs=SMALL, seed=1)
    model.learn(64)
    assert model.logger.name_to_value["train/clip_fraction"] == 0.0
    assert abs(model.logger.name_to_value["train/approx_kl"]) < 1e-7


@pytest.mark.parametrize("cls", ALL)
def test_predict_deterministic_is_deterministic(cls: type) -> None:
    policy = make_policy(cls)
    obs = {k: v.numpy() for k, v in random_obs().items()}
    a1, _ = policy.predict(obs, deterministic=True)
    a2, _ = policy.predict(obs, deterministic=True)
    assert np.array_equal(a1, a2)


@pytest.mark.parametrize("cls", ALL)
def test_plain_ppo_learns_without_error(cls: type) -> None:
    model = PPO(cls, CommRelayEnv(), n_steps=32, batch_size=16, n_epochs=2, policy_kwargs=SMALL, seed=0)
    model.learn(64)
    assert np.isfinite(model.logger.name_to_value["train/loss"])


# -- save / load -----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("cls", ALL)
def test_policy_only_save_load_round_trip(cls: type, tmp_path: Any) -> None:
    kwargs = {"eta_trust": 0.25} if cls is TrustCommPolicy else {}
    policy = make_policy(cls, **kwargs)
    policy.set_attack(ConstantAttack(0.9))
    policy.save(str(tmp_path / "policy.pth"))
    loaded = cls.load(str(tmp_path / "policy.pth"))
    assert loaded.attack is None  # attacks never travel with a checkpoint
    assert "attack" not in " ".join(loaded.state_dict())
    policy.set_attack(None)
    obs = {k: v.numpy() for k, v in random_obs().items()}
    assert np.array_equal(policy.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    if cls is TrustCommPolicy:
        assert loaded.eta_trust == 0.25


def test_attack_module_is_not_registered_as_submodule() -> None:
    class ModuleAttack(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.scale = torch.nn.Parameter(torch.ones(1))

        def perturb(self, messages, attacker_mask, victim_logits_fn, comm_mask):  # type: ignore[no-untyped-def]
            return messages * self.scale

    policy = make_policy(TrustCommPolicy)
    keys = set(policy.state_dict())
    policy.set_attack(ModuleAttack())
    assert set(policy.state_dict()) == keys
    assert all(p is not policy.attack.scale for p in policy.parameters())


def test_eta_trust_one_makes_the_policy_immune_to_any_message() -> None:
    """eq. 3 wiring end to end: with every sender blocked, receivers use f_Rec(m_ToM, h) only, so what the attacker
    sends cannot change any logit; at eta_trust = 0 (nothing blocked) it does."""
    obs = random_obs()
    policy = make_policy(TrustCommPolicy, eta_trust=1.0)
    clean = policy.action_logits(obs)
    policy.set_attack(ConstantAttack(-0.9))
    assert torch.equal(policy.action_logits(obs), clean)
    policy.eta_trust = 0.0
    policy.set_attack(None)
    clean = policy.action_logits(obs)
    policy.set_attack(ConstantAttack(-0.9))
    assert not torch.allclose(policy.action_logits(obs), clean)


def test_complete_graph_option_hears_every_agent_in_range():
    """graph="complete": the adjacency is exactly comm_mask (no scheduler), for MAGIC and TrustComm."""
    import torch

    from sb3_trustcomm.policies.networks import CommObs, MagicNetwork, TrustCommNetwork

    b, n = 3, 4
    obs = CommObs(
        torch.randn(b, n, 10), torch.randn(b, n, 4), torch.randn(b, n, 5, 4),
        (torch.rand(b, n, n) > 0.4).float() * (1 - torch.eye(n)), torch.ones(b, n), torch.zeros(b, n),
    )  # fmt: skip
    for cls in (MagicNetwork, TrustCommNetwork):
        out = cls(n, 10, 4, graph="complete")(obs)
        assert torch.equal(out.adjacency, obs.comm_mask)
        assert cls(n, 10, 4)(obs).adjacency.le(obs.comm_mask).all()
    with pytest.raises(ValueError, match="graph"):
        MagicNetwork(n, 10, 4, graph="full")


# -- typed configs, the attack seam, one pipeline --------------------------------------------------------------------
def test_network_configs_are_frozen_dataclasses_validated_in_one_place() -> None:
    from sb3_trustcomm.policies.configs import MagicConfig, TrustCommConfig

    cfg = TrustCommConfig.from_kwargs({"msg_dim": 8, "eta_trust": 1})
    assert cfg.msg_dim == 8 and cfg.eta_trust == 1.0 and type(cfg.eta_trust) is float  # int accepted for a float
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.msg_dim = 4  # type: ignore[misc]
    for bad, match in (
        ({"eta_trust": 1.5}, r"'eta_trust' must be a float in \[0, 1\], got 1.5"),
        ({"eta_trust": True}, r"'eta_trust' must be float"),
        ({"msg_dim": 0}, r"'msg_dim' must be > 0"),
        ({"msg_dim": 8.0}, r"'msg_dim' must be int"),
        ({"gumbel_noise": "gauss"}, r"'gumbel_noise' must be one of"),
        ({"activation": "swish"}, r"'activation' must be one of"),
        ({"mgs_dim": 8}, r"unknown option\(s\) \['mgs_dim'\]"),
    ):
        with pytest.raises(ValueError, match=match):
            TrustCommConfig.from_kwargs(bad)
    assert {f.name for f in dataclasses.fields(MagicConfig)} < {f.name for f in dataclasses.fields(TrustCommConfig)}
    policy = make_policy(TrustCommPolicy, eta_trust=0.3)
    assert isinstance(policy.mlp_extractor.config, TrustCommConfig) and policy.comm_config["eta_trust"] == 0.3
    policy.eta_trust = 0.7  # a new validated config, seen by the saved constructor parameters
    assert policy.mlp_extractor.config.eta_trust == 0.7 and policy._get_constructor_parameters()["eta_trust"] == 0.7


def test_attack_seam_is_a_protocol_and_one_pipeline_serves_magic_and_trustcomm() -> None:
    import ast
    from pathlib import Path

    import sb3_trustcomm.policies as policies_pkg
    from sb3_trustcomm.attacks import make_attack
    from sb3_trustcomm.policies.networks import MagicNetwork, MessageAttackLike, TrustCommNetwork

    assert isinstance(make_attack("pgd"), MessageAttackLike) and isinstance(ConstantAttack(0.5), MessageAttackLike)
    assert not isinstance(object(), MessageAttackLike)
    for path in Path(policies_pkg.__file__).parent.glob("*.py"):  # the seam is typed without importing attacks/
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom | ast.Import):
                names = [node.module or ""] if isinstance(node, ast.ImportFrom) else [a.name for a in node.names]
                assert not any(n.startswith("sb3_trustcomm.attacks") for n in names), (path.name, names)
    assert "communicate" in vars(MagicNetwork) and "communicate" not in vars(TrustCommNetwork)
    magic = make_policy(MagicPolicy).mlp_extractor
    assert magic.trust_net is None and magic.eta_trust is None
    out = make_policy(MagicPolicy).comm_forward(random_obs())
    assert out.trust is None and out.blocked is None and out.reconstructed is None and out.received is not None
