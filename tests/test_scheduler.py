"""The learned communication graph: one density definition for training logs and evaluation (hand-counted), the
attacker's share of scheduled steps, and that an unscheduled attacker reaches no one."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_trustcomm.comm.stats import StatsPool
from sb3_trustcomm.envs.toy import CommRelayEnv
from sb3_trustcomm.evaluation import evaluate, format_table
from sb3_trustcomm.ppo_trustcomm import TrustCommPPO

# short range and dead agents: the in-range pairs change from step to step and some steps have none
SPARSE = {"n_agents": 4, "horizon": 6, "comm_range": 1.2, "speed": 0.5, "dead_prob": 0.3, "attackers": (0,)}


def _record_forwards(policy) -> list[dict[str, torch.Tensor]]:
    """Wrap ``policy.comm_forward`` so every forward's graph (``last_comm``) is kept: the recorded episode."""
    record: list[dict[str, torch.Tensor]] = []
    original = policy.comm_forward

    def recording(obs):
        out = original(obs)
        record.append({key: value.clone() for key, value in policy.last_comm.items()})
        return out

    policy.comm_forward = recording
    return record


def _hand_density(steps: list[dict[str, torch.Tensor]]) -> tuple[float, float]:
    """(sum of scheduled pairs, sum of in-range pairs) counted edge by edge, no tensor reductions over pairs."""
    scheduled = in_range = 0
    for step in steps:
        adj, comm, alive = step["adjacency"].numpy(), step["comm_mask"].numpy(), step["alive"].numpy()
        for b in range(adj.shape[0]):
            for i in range(adj.shape[1]):
                for j in range(adj.shape[2]):
                    if i != j and alive[b, i] > 0.5 and alive[b, j] > 0.5 and comm[b, i, j] > 0.5:
                        in_range += 1
                        scheduled += int(adj[b, i, j] > 0.5)
                    else:
                        assert adj[b, i, j] == 0.0  # never scheduled outside comm_mask
    return scheduled, in_range


@pytest.fixture(scope="module")
def learned_magic():
    return TrustCommPPO("MagicPolicy", CommRelayEnv(SPARSE), n_steps=16, batch_size=16, seed=0, device="cpu")


def test_evaluation_density_is_scheduled_over_in_range_pairs_by_hand_count(learned_magic):
    policy = learned_magic.policy
    record = _record_forwards(policy)
    try:
        result = evaluate(learned_magic, CommRelayEnv, n_episodes=3, seeds=[0], env_kwargs={"config": SPARSE})
    finally:
        del policy.comm_forward
    scheduled, in_range = _hand_density(record)
    pairs_per_step = [float(s["comm_mask"].sum()) for s in record]
    # the case that separates the definitions: steps without any in-range pair, and a varying number of pairs
    assert 0.0 in pairs_per_step and len(set(pairs_per_step)) > 2
    assert 0 < scheduled < in_range
    assert result.comm_stats["adjacency_density"] == pytest.approx(scheduled / in_range, rel=1e-6)
    assert result.comm_stats["in_range_pairs"] == pytest.approx(in_range / len(record), rel=1e-6)
    per_step_mean = np.mean([float(s["adjacency"].sum()) / max(float(s["comm_mask"].sum()), 1.0) for s in record])
    assert abs(per_step_mean - scheduled / in_range) > 0.02  # the old per-step mean is a different number


def test_vectorised_evaluation_pools_the_same_way(learned_magic):
    cfg = {"config": SPARSE}
    seq = evaluate(learned_magic, CommRelayEnv, n_episodes=4, seeds=[0, 1], env_kwargs=cfg)
    vec = evaluate(learned_magic, CommRelayEnv, n_episodes=4, seeds=[0, 1], env_kwargs=cfg, n_envs=3)
    for key in ("adjacency_density", "in_range_pairs", "attacked_frac"):
        assert vec.comm_stats[key] == pytest.approx(seq.comm_stats[key], abs=1e-9)
    # the result's value is the mean of the per-block pooled ratios
    blocks = [b["comm_stats"]["adjacency_density"] for b in seq.per_seed]
    assert seq.comm_stats["adjacency_density"] == pytest.approx(np.mean(blocks))


class _GraphRecorder(BaseCallback):
    """Keeps the graph of the rollout forward after every env step (what CommMetricsCallback reads)."""

    def __init__(self) -> None:
        super().__init__()
        self.rollouts: list[list[dict[str, torch.Tensor]]] = []

    def _on_rollout_start(self) -> None:
        self.rollouts.append([])

    def _on_step(self) -> bool:
        self.rollouts[-1].append({k: v.clone() for k, v in self.model.policy.last_comm.items()})
        return True


@pytest.mark.parametrize("policy", ["MagicPolicy", "TrustCommPolicy"])
def test_training_log_density_is_the_same_hand_count(tmp_path, policy):
    """``comm/adjacency_density`` of each progress.csv row = scheduled / in-range pairs of that rollout, pooled over
    both envs and all steps (and ``comm/trust_mean`` the mean trust over the rollout's in-range pairs)."""
    env = DummyVecEnv([lambda s=s: CommRelayEnv({**SPARSE, "horizon": 5}) for s in range(2)])
    env.seed(3)
    model = TrustCommPPO(policy, env, n_steps=8, batch_size=16, n_epochs=1, seed=0, device="cpu")
    model.set_logger(configure(str(tmp_path), ["csv"]))
    recorder = _GraphRecorder()
    model.learn(48, callback=recorder)  # 3 rollouts of 8 steps x 2 envs, one log row each
    with open(tmp_path / "progress.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(recorder.rollouts) == 3
    for row, steps in zip(rows, recorder.rollouts, strict=True):
        scheduled, in_range = _hand_density(steps)
        assert float(row["comm/adjacency_density"]) == pytest.approx(scheduled / in_range, rel=1e-6)
        if policy == "TrustCommPolicy":
            trust_sum = sum(float((s["trust"].unsqueeze(1) * s["comm_mask"]).sum()) for s in steps)
            assert float(row["comm/trust_mean"]) == pytest.approx(trust_sum / in_range, rel=1e-5)


def test_stats_pool_ratio_of_sums_and_empty_denominator():
    pool = StatsPool()
    pool.add({"adjacency_density": 1.0, "in_range_pairs": 2.0, "extra": 4.0})
    pool.add({"adjacency_density": 0.0, "in_range_pairs": 0.0, "extra": 2.0, "skip": [1, 2], "nan": math.nan})
    pool.add({"adjacency_density": 0.25, "in_range_pairs": 8.0, "extra": 0.0, "flag": True})
    means = pool.means()
    assert means["adjacency_density"] == pytest.approx((2.0 + 0.0 + 2.0) / 10.0)  # not mean(1, 0, 0.25)
    assert means["extra"] == pytest.approx(2.0) and means["in_range_pairs"] == pytest.approx(10.0 / 3)
    assert set(means) == {"adjacency_density", "in_range_pairs", "extra"}
    empty = StatsPool()
    empty.add({"attacker_scheduled_share": 0.0, "attacked_senders": 0.0})
    assert math.isnan(empty.means()["attacker_scheduled_share"])  # no attacked step: undefined, not 0


# --------------------------------------------------------------------------- the attacks see the graph
def test_attacker_scheduled_share_by_hand_count_and_in_the_table(learned_magic):
    policy = learned_magic.policy
    record = _record_forwards(policy)
    try:
        attacked = evaluate(
            learned_magic, CommRelayEnv, attack=("gaussian", {"sigma": 0.5}), n_episodes=3, seeds=[0],
            env_kwargs={"config": SPARSE},
        )  # fmt: skip
    finally:
        del policy.comm_forward
    clean = evaluate(learned_magic, CommRelayEnv, n_episodes=3, seeds=[0], env_kwargs={"config": SPARSE})
    senders = heard = 0
    for step in record:  # the attacker (agent 0, alive) sends noise on every step: all its steps are attacked
        if step["alive"][0, 0] > 0.5:
            senders += 1
            heard += int(step["adjacency"][0, :, 0].sum() > 0)
    assert 0 < heard < senders
    assert attacked.comm_stats["attacker_scheduled_share"] == pytest.approx(heard / senders)
    assert math.isnan(clean.comm_stats["attacker_scheduled_share"])  # no attacked step
    lines = format_table([clean, attacked]).splitlines()
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    col = header.index("attacker scheduled")
    assert header[col - 1] == "success"
    assert lines[2].strip("|").split("|")[col].strip() == "-"
    assert lines[3].strip("|").split("|")[col].strip() == f"{100 * heard / senders:.1f}%"


# few iterations (the property does not depend on them); replay: the previous call's messages (2nd call attacked)
ATTACK_PARAMS = {
    "pgd": {"steps": 3},
    "adaptive_pgd": {"steps": 3, "restarts": 1},
    "selective": {"steps": 3, "restarts": 1, "block_steps": 2},
    "mimic": {"rounds": 2, "candidates": 3},
    "replay": {"delay": 1},
}


def _attack(name: str):
    from sb3_trustcomm.attacks import make_attack

    return make_attack(name, **ATTACK_PARAMS.get(name, {}), track_flips=False, seed=0)


def _batch(cfg: dict, n: int = 6) -> dict[str, np.ndarray]:
    """``n`` observations of one CommRelay episode stacked as a batch."""
    env, rows = CommRelayEnv(cfg), []
    obs, _ = env.reset(seed=1)
    for _ in range(n):
        rows.append(obs)
        obs, *_ = env.step(np.zeros(cfg["n_agents"], dtype=int))
    return {key: np.stack([r[key] for r in rows]) for key in rows[0]}


def _close_attacker_columns(net) -> None:
    """The scheduler decides not to schedule the attacker (its column of G is 0); everything after it runs as is."""
    schedule = type(net).schedule

    def closed(obs, enc, used):
        return schedule(net, obs, enc, used) * (1.0 - obs.attacker).unsqueeze(1)

    net.schedule = closed


def _outputs(policy, obs_tensor, attack) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(per-agent logits, values, G) of the last forward with ``attack`` attached (replay: the second one)."""
    policy.set_attack(attack)
    try:
        with torch.no_grad():
            for _ in range(2 if getattr(attack, "name", "") == "replay" else 1):
                out = policy.comm_forward(obs_tensor)
        return policy.action_net.per_agent(out.latent_pi), policy.value_net(out.latent_vf), out.adjacency
    finally:
        policy.set_attack(None)


@pytest.mark.parametrize("policy_name", ["MagicPolicy", "TrustCommPolicy", "AMEPolicy"])
def test_an_unscheduled_attacker_reaches_no_one_under_every_attack(policy_name):
    """For every registered attack (white-box adaptive ones where the policy has the modules they need): the attacker's
    message moves no other edge of the learned graph, and once its column of G is closed no agent's action logits and
    no value change. With the column open the same attacks do change the receivers' logits (the test can fail)."""
    from sb3_trustcomm.attacks import available_attacks
    from sb3_trustcomm.comm.view import MissingModuleError

    cfg = {"n_agents": 4, "horizon": 8, "comm_range": 3.0, "attackers": (0,)}  # everyone hears the attacker
    model = TrustCommPPO(policy_name, CommRelayEnv(cfg), n_steps=16, batch_size=16, seed=0, device="cpu")
    policy = model.policy
    obs, _ = policy.obs_to_tensor(_batch(cfg))
    clean_logits, _, clean_graph = _outputs(policy, obs, None)
    changed_open, tried = [], []
    from sb3_trustcomm.evaluation.ensemble import is_ensemble

    for name in available_attacks():
        if is_ensemble(_attack(name)):
            continue  # worst_case: scored per episode by the harness, never attached; its members are registered attacks
        try:
            logits, _, graph = _outputs(policy, obs, _attack(name))
        except MissingModuleError:
            continue  # e.g. adaptive_pgd on MAGIC: refused before anything runs
        tried.append(name)
        assert torch.equal(graph[:, :, 1:], clean_graph[:, :, 1:]), name  # only the attacker's own column may move
        changed_open.append(not torch.allclose(logits[:, 1:], clean_logits[:, 1:], atol=1e-6))
    assert tried and sum(changed_open) >= len(tried) // 2, dict(zip(tried, changed_open, strict=True))

    _close_attacker_columns(policy.mlp_extractor)
    closed_logits, closed_values, closed_graph = _outputs(policy, obs, None)
    assert closed_graph[:, :, 0].sum() == 0 and closed_graph[:, :, 1:].sum() > 0
    for name in tried:
        logits, values, _ = _outputs(policy, obs, _attack(name))
        assert torch.allclose(logits, closed_logits, atol=1e-6, rtol=0), name
        assert torch.allclose(values, closed_values, atol=1e-6, rtol=0), name


# --------------------------------------------------------------------------- the gate learns who is needed
N_SYMBOL = 4
GATE_STEPS = 300  # one training budget for every assertion on the trained gate
GATE_PRICE = 0.03  # sched_cost of the trained gate


def _relay_batch(size: int, gen: torch.Generator):
    """Receiver 0 must output the symbol only sender 1 sees; sender 2 sees an independent symbol (useless to 0).

    Sender 2 does not hear sender 1 (``comm_mask[2, 1] = 0``): otherwise the second GAT round relays sender 1's symbol
    to receiver 0 through sender 2, and the edge 0 <- 2 would be redundant rather than useless."""
    from sb3_trustcomm.policies.networks import CommObs

    n = 3
    needed, useless = torch.randint(N_SYMBOL, (size,), generator=gen), torch.randint(N_SYMBOL, (size,), generator=gen)
    obs = torch.zeros(size, n, 2 * N_SYMBOL)
    rows = torch.arange(size)
    obs[rows, 1, needed] = 1.0
    obs[rows, 2, N_SYMBOL + useless] = 1.0
    obs[:, 0] = 0.1 * torch.rand(size, 2 * N_SYMBOL, generator=gen)  # the receiver sees nothing useful
    pose = torch.rand(size, n, 4, generator=gen)
    comm = (1.0 - torch.eye(n)).expand(size, n, n).clone()
    comm[:, 2, 1] = 0.0
    cobs = CommObs(obs, pose, pose.unsqueeze(2).repeat(1, 1, 2, 1), comm, torch.ones(size, n), torch.zeros(size, n))
    return cobs, needed


def _train_gate(**scheduler: object) -> tuple[dict[str, float], dict[str, float]]:
    """The real MAGIC network (hashed-Gumbel scheduler + 2 GAT rounds) trained by supervision of receiver 0 only,
    ``GATE_STEPS`` Adam steps: the scheduler learns through its straight-through gradient alone. Returns the gates
    (mean hard sample of 0 <- 1 and 0 <- 2 on a held-out batch) and the accuracy before and after."""
    from torch import nn

    from sb3_trustcomm.policies.networks import MagicNetwork

    torch.manual_seed(0)
    net = MagicNetwork(3, 2 * N_SYMBOL, 4, hidden_dim=32, msg_dim=8, latent_dim=32, critic_dim=4, sched_hidden=16,
                       gat_hidden=8, gat_heads=2, **scheduler)  # fmt: skip
    head = nn.Linear(32, N_SYMBOL)
    opt = torch.optim.Adam([*net.parameters(), *head.parameters()], lr=3e-3)
    test_obs, test_target = _relay_batch(512, torch.Generator().manual_seed(1))

    def measure() -> dict[str, float]:
        with torch.no_grad():
            out = net(test_obs)
            accuracy = (head(out.latent_pi[:, 0]).argmax(-1) == test_target).float().mean()
            return {"needed": float(out.adjacency[:, 0, 1].mean()), "useless": float(out.adjacency[:, 0, 2].mean()),
                    "accuracy": float(accuracy)}  # fmt: skip

    before = measure()
    gen = torch.Generator().manual_seed(0)
    for _ in range(GATE_STEPS):
        cobs, target = _relay_batch(64, gen)
        loss = torch.nn.functional.cross_entropy(head(net(cobs).latent_pi[:, 0]), target)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return before, measure()


@pytest.fixture(scope="module")
def trained_gate():  # ~20-50 s under load: the tests using it are slow
    """The marginal gradient of the learned graph and a price on open gates (docs/notes/learned-scheduler.md)."""
    return _train_gate(sched_gradient="marginal", sched_cost=GATE_PRICE)


@pytest.mark.slow
def test_trained_scheduler_opens_the_gate_of_the_needed_sender(trained_gate):
    before, after = trained_gate
    assert before["needed"] < 0.7 and before["accuracy"] < 0.5  # starts about half open, at chance
    assert after["accuracy"] > 0.95  # solved: only possible by hearing sender 1
    # the gate of the needed sender opened (hard Gumbel samples, held-out batch); under the price it may stay closed
    # on one of the 4 symbols, which the receiver then reads from the silence (at most 1/4 closed)
    assert after["needed"] > 0.7


@pytest.mark.slow
def test_trained_scheduler_closes_the_gate_of_the_useless_sender(trained_gate):
    before, after = trained_gate
    assert before["useless"] > 0.3  # it was open on a third of the samples or more
    assert after["useless"] < 0.1 and after["useless"] < after["needed"] - 0.3


@pytest.mark.slow
@pytest.mark.parametrize(
    ("scheduler", "closed"),
    [({"sched_gradient": "masked", "sched_cost": 0.0}, False), ({"sched_gradient": "masked", "sched_cost": GATE_PRICE}, True)],
    ids=["masked-no-price", "masked-same-price"],
)
def test_masked_gradient_cannot_tell_the_senders_apart(scheduler, closed):
    """MAGIC's masked gradient with the same budget: without a price both gates open; with the same price both close
    (a closed gate gets no gradient, so the needed one never reopens)."""
    _, after = _train_gate(**scheduler)
    if closed:
        assert after["needed"] < 0.3 and after["accuracy"] < 0.6
    else:
        assert after["needed"] > 0.95 and after["useless"] > 0.95


# --------------------------------------------------------------------------- configs with either graph
GRAPH_CONFIG = """
TrustComm/CommRelay-v0:
  policy: {policy}
  n_timesteps: !!float 64
  n_envs: 2
  n_steps: 16
  batch_size: 32
  n_epochs: 1
  policy_kwargs: {{graph: {graph}, msg_dim: 4, hidden_dim: 16, latent_dim: 16, critic_dim: 16}}
  env_kwargs:
    config: {{n_agents: 4, horizon: 6, comm_range: 1.2, speed: 0.5, dead_prob: 0.3, attackers: [0]}}
"""


@pytest.mark.parametrize("graph", ["learned", "complete"])
@pytest.mark.parametrize("policy", ["MagicPolicy", "TrustCommPolicy"])
def test_config_with_either_graph_trains_saves_and_loads(tmp_path, policy, graph):
    """``trustcomm train`` with ``policy_kwargs.graph``: the option reaches the network, survives save / load, and the
    complete graph's density is exactly 1 in the training log and in the evaluation (every in-range pair heard)."""
    from sb3_trustcomm.experiment.cli import main
    from sb3_trustcomm.experiment.logs import read_progress

    config = tmp_path / "cfg.yml"
    config.write_text(GRAPH_CONFIG.format(policy=policy, graph=graph))
    run = tmp_path / "run"
    argv = ["train", "--env", "TrustComm/CommRelay-v0", "-c", str(config), "--out", str(run), "--no-progress-bar"]
    assert main(argv) == 0
    loaded = TrustCommPPO.load(run / "model.zip", device="cpu")
    assert type(loaded.policy).__name__ == policy and loaded.policy.mlp_extractor.config.graph == graph
    density = read_progress(run)["comm/adjacency_density"]
    env_kwargs = {"config": {**SPARSE, "horizon": 6}}
    result = evaluate(loaded, CommRelayEnv, n_episodes=2, seeds=[0], env_kwargs=env_kwargs)
    if graph == "complete":
        assert all(d == 1.0 for d in density) and result.comm_stats["adjacency_density"] == 1.0
    else:
        # the scheduler is in use: an untrained gate is about half open
        assert all(0.0 < d < 1.0 for d in density) and 0.0 < result.comm_stats["adjacency_density"] < 1.0
    obs, _ = CommRelayEnv(SPARSE).reset(seed=2)
    again = TrustCommPPO.load(run / "model.zip", device="cpu")
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], again.predict(obs, deterministic=True)[0])


def test_config_with_an_unknown_graph_is_refused_naming_it(tmp_path):
    from sb3_trustcomm.config import load_config
    from sb3_trustcomm.envs.config import ConfigError

    config = tmp_path / "cfg.yml"
    config.write_text(GRAPH_CONFIG.format(policy="MagicPolicy", graph="full"))
    with pytest.raises(ConfigError, match="graph") as info:
        load_config(config, "TrustComm/CommRelay-v0")
    assert "full" in str(info.value)


# --------------------------------------------------------------------------- Fig. 6
def _fig6_main():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "experiments" / "paper" / "fig6.py"
    spec = importlib.util.spec_from_file_location("fig6", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.main


def test_fig6_script_draws_graph_and_trust_of_an_attacked_episode(tmp_path, capsys):
    model = TrustCommPPO("TrustCommPolicy", CommRelayEnv(SPARSE), n_steps=16, batch_size=16, seed=0, device="cpu")
    model.save(tmp_path / "model.zip")
    out = tmp_path / "fig6"
    argv = [str(tmp_path / "model.zip"), "--env", "TrustComm/CommRelay-v0", "--attack", "gaussian:sigma=0.5",
            "--max-steps", "5", "--panels", "3", "--out", str(out)]  # fmt: skip
    assert _fig6_main()(argv) == 0
    assert (out / "fig6.png").stat().st_size > 10_000 and (out / "trust_heatmap.png").is_file()
    episode = __import__("json").loads((out / "episode.json").read_text())
    assert episode["attackers"] == [0] and len(episode["adjacency"]) == 5
    share = float(np.mean([np.asarray(a)[:, 0].sum() > 0 for a in episode["adjacency"]]))
    assert f"{share:.2f}" in capsys.readouterr().out


def test_fig6_script_refuses_a_model_without_a_learned_scheduler(tmp_path, capsys):
    model = TrustCommPPO("TrustCommPolicy", CommRelayEnv(SPARSE), n_steps=16, batch_size=16, seed=0, device="cpu",
                         policy_kwargs={"graph": "complete"})  # fmt: skip
    model.save(tmp_path / "model.zip")
    out = tmp_path / "fig6"
    with pytest.raises(SystemExit):
        _fig6_main()([str(tmp_path / "model.zip"), "--env", "TrustComm/CommRelay-v0", "--out", str(out)])
    assert "graph='complete'" in capsys.readouterr().err and not out.exists()
