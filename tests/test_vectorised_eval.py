"""Vectorised evaluation (``evaluate(..., n_envs=K)``): the sequential path's episodes, per-episode results and
aggregate metrics, K envs in lockstep; bad ``n_envs`` refused before any episode; attacks independent per batch row."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
import yaml

import sb3_trustcomm  # noqa: F401  (registers the ids)
from sb3_trustcomm.attacks import make_attack
from sb3_trustcomm.attacks.noise import ReplayAttack
from sb3_trustcomm.config import ConfigError
from sb3_trustcomm.evaluation import evaluate
from sb3_trustcomm.experiment.campaign.spec import load_spec
from sb3_trustcomm.experiment.cli import main
from sb3_trustcomm.experiment.training import load_model

ROOT = Path(__file__).resolve().parent.parent
CKPT = ROOT / "checkpoints/TrustComm-Intersection-v1"
ENV = "TrustComm/Intersection-v1"
KW = {"config": {"n_agents": 4}}
PER_CALL = ("calls", "last_rows_seen", "last_rows_attacked")  # counters of batched calls, not of env steps


class _EpisodeLog(gym.Wrapper):
    """Records (seed, return, length, success, crashed) of every episode into a shared dict keyed by seed."""

    def __init__(self, env: gym.Env, log: dict[int, list]) -> None:
        super().__init__(env)
        self.log, self.seed = log, None

    def reset(self, *, seed=None, options=None):
        self.seed = seed
        self.log[seed] = [0.0, 0, False, False]
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        rec = self.log[self.seed]
        rec[0] += float(reward)
        rec[1] += 1
        rec[3] = rec[3] or bool(np.any(info.get("crashed", False)))
        if terminated or truncated:
            rec[2] = bool(info.get("is_success", False))
        return obs, reward, terminated, truncated, info


def _logged_env(log: dict[int, list]):
    def make(config=None, **kwargs):
        return _EpisodeLog(gym.make(ENV, config=config, **kwargs), log)

    make.__name__ = ENV
    return make


def _comparable(result) -> dict:
    d = result if isinstance(result, dict) else result.to_dict()
    d.pop("wall_time_s")
    for block in d["per_seed"]:
        for key in PER_CALL:
            block.get("attack_stats", {}).pop(key, None)
    return json.loads(json.dumps(d))


def _run(model, attack, n_envs: int, n_episodes: int = 4, seeds=(0,)):
    log: dict[int, list] = {}
    result = evaluate(model, _logged_env(log), attack=attack, n_episodes=n_episodes, seeds=list(seeds), env_kwargs=KW,
                      n_envs=n_envs)  # fmt: skip
    return result, log


@pytest.fixture(scope="module")
def trustcomm():
    torch.set_num_threads(1)
    return load_model(CKPT / "trustcomm_complete/s0/pretrain/model.zip")


def _assert_same(model, attack, n_episodes=4, seeds=(0,)):
    seq, seq_log = _run(model, attack, 1, n_episodes, seeds)
    vec, vec_log = _run(model, attack, 3, n_episodes, seeds)
    assert len(seq_log) == n_episodes * len(seeds)
    assert vec_log == seq_log  # every episode: same seed, return, length, success, crash
    assert _comparable(vec) == _comparable(seq)  # blocks, flips, trust / blocked share, detection AUC, comm stats
    return seq


# 4 episodes on 3 envs: slot 0..2 start episodes 0-2, the first to finish takes episode 3, the others idle
@pytest.mark.parametrize(
    "attack",
    [None, ("pgd", {"epsilon": 0.5, "steps": 2, "beta": 0.3}), ("replay", {"delay": 2}), "sign_flip", "nan"],
    ids=["clean", "pgd", "replay", "sign_flip", "nan"],
)
def test_vectorised_episodes_and_metrics_equal_the_sequential_ones(trustcomm, attack):
    seq = _assert_same(trustcomm, attack)
    assert seq.detection is not None and seq.detection.n_samples > 0
    if attack is not None:
        assert seq.per_seed[0]["attack_stats"]["victims_seen"] > 0


@pytest.mark.slow
@pytest.mark.parametrize(
    "attack",
    [
        ("adaptive_pgd", {"steps": 3, "restarts": 2}),  # restarts > 2 draw random starts per batch
        ("selective", {"steps": 2, "block_steps": 2}),
        ("mimic", {"rounds": 2, "candidates": 3}),
        ("pgd", {"epsilon": 0.5, "steps": 10, "beta": 0.0}),
    ],
    ids=["adaptive_pgd", "selective", "mimic", "pgd10"],
)
def test_vectorised_white_box_attacks_equal_the_sequential_ones(trustcomm, attack):
    seq = _assert_same(trustcomm, attack, n_episodes=5, seeds=(0, 1))
    assert seq.per_seed[0]["attack_stats"]["rows_attacked"] > 0


def test_vectorised_ame_certificate_equals_the_sequential_one():
    ame = load_model(CKPT / "ame/s0/pretrain/model.zip")
    seq = _assert_same(ame, None, n_episodes=3)
    assert 0.0 <= seq.comm_stats["ame_certified_frac"] <= 1.0


def test_random_attack_is_reproducible_for_a_given_n_envs(trustcomm):
    a, log_a = _run(trustcomm, ("gaussian", {"sigma": 0.5}), 3, n_episodes=3)
    b, log_b = _run(trustcomm, ("gaussian", {"sigma": 0.5}), 3, n_episodes=3)
    assert log_a == log_b and _comparable(a) == _comparable(b)


@pytest.mark.parametrize("bad", [0, -2, 2.5, "3", True, None])
def test_bad_n_envs_is_a_config_error_before_any_episode(bad):
    built = []

    def env(**kwargs):
        built.append(kwargs)
        raise AssertionError("no env may be built for a bad n_envs")

    with pytest.raises(ConfigError, match="n_envs"):
        evaluate(object(), env, n_episodes=2, seeds=[0], n_envs=bad)
    assert not built


def test_n_envs_with_sampled_actions_is_refused():
    with pytest.raises(ConfigError, match=r"n_envs=2 needs deterministic=True"):
        evaluate(object(), ENV, n_episodes=2, seeds=[0], deterministic=False, n_envs=2)


def test_campaign_spec_validates_evaluation_n_envs(tmp_path):
    from tests.test_campaign import tiny_spec

    spec = load_spec(tiny_spec(tmp_path))
    assert spec.evaluation["n_envs"] == 1
    good = tiny_spec(tmp_path, evaluation={"n_episodes": 4, "seeds": [0], "attacks": ["pgd"], "n_envs": 4})
    assert load_spec(good).evaluation["n_envs"] == 4
    for bad in (0, 1.5, "four"):
        path = tmp_path / "bad.yml"
        data = yaml.safe_load(good.read_text())
        data["evaluation"]["n_envs"] = bad
        path.write_text(yaml.safe_dump(data))
        with pytest.raises(ConfigError, match=r"evaluation\.n_envs"):
            load_spec(path)


def test_cli_evaluate_n_envs(tmp_path, capsys):
    model = str(CKPT / "trustcomm_complete/s0/pretrain/model.zip")
    with pytest.raises(SystemExit):
        main(["evaluate", model, "--env", ENV, "--n-envs", "0"])
    assert "--n-envs" in capsys.readouterr().err
    outs = []
    for k in ("1", "2"):
        out = tmp_path / f"eval{k}.json"
        args = ["--n-episodes", "2", "--seeds", "0", "--attack", "pgd:epsilon=0.5,steps=2", "--n-envs", k, "--out", str(out)]
        assert main(["evaluate", model, "--env", ENV, *args]) == 0
        outs.append([_comparable(r) for r in json.loads(out.read_text())["results"]])
    assert outs[0] == outs[1]


# ------------------------------------------------------------------------------------------- per-row attack state
def _replay_outputs(attack: ReplayAttack, steps: list[tuple[list[int], torch.Tensor, torch.Tensor]]) -> list[torch.Tensor]:
    out = []
    for rows, messages, att in steps:
        attack.env_rows = rows
        comm = torch.ones(messages.shape[0], 3, 3) - torch.eye(3)
        out.append(attack.perturb(messages, att, lambda m: torch.zeros(m.shape[0], 3, 2), comm))
    return out


def test_replay_keeps_one_history_per_env_row():
    """Batched replay (rows = env slots, an idle env leaves the batch, a row without attacker does not advance its
    history) sends exactly what one replay per env sends."""
    g = torch.Generator().manual_seed(0)
    n_steps, envs = 7, 3
    msgs = torch.rand(n_steps, envs, 3, 2, generator=g) * 2 - 1
    att = torch.zeros(n_steps, envs, 3, dtype=torch.bool)
    att[..., 1] = True
    att[2, 0, 1] = False  # env 0 has no attacker at step 2
    active = [[0, 1, 2]] * 4 + [[0, 2]] * 3  # env 1 idles from step 4
    batched = ReplayAttack(delay=2, track_flips=False)
    batched.reset(seed=0)
    steps = [(rows, msgs[t, rows], att[t, rows]) for t, rows in enumerate(active)]
    got = _replay_outputs(batched, steps)
    for env in range(envs):
        single = ReplayAttack(delay=2, track_flips=False)
        single.reset(seed=0)
        for t, rows in enumerate(active):
            if env not in rows:
                continue
            want = _replay_outputs(single, [(None, msgs[t, env][None], att[t, env][None])])[0]
            torch.testing.assert_close(got[t][rows.index(env)], want[0], rtol=0, atol=0)
    batched.reset_episode(env=2)  # env 2's next episode starts from scratch; env 0 keeps its history
    fresh = _replay_outputs(batched, [([0, 2], msgs[0, [0, 2]], att[0, [0, 2]])])[0]
    torch.testing.assert_close(fresh[1], msgs[0, 2], rtol=0, atol=0)
    assert not torch.equal(fresh[0, 1], msgs[0, 0, 1])


def test_pgd_rows_do_not_depend_on_the_rest_of_the_batch():
    """PGD with the beta gate (some rows gated off, early stop when none is left) on a row-independent victim
    function: each row of a batch equals that row attacked alone."""
    g = torch.Generator().manual_seed(1)
    w = torch.randn(3, 3, 2, 4, generator=g)  # receiver i's logits from sender j's message: (N, N, D, A)

    def logits(m):  # (B, N, D) -> (B, N, A)
        return torch.einsum("bjd,ijda->bia", m, w)

    msgs = torch.rand(8, 3, 2, generator=g) * 2 - 1
    att = torch.zeros(8, 3, dtype=torch.bool)
    att[:, 0] = True
    comm = torch.ones(8, 3, 3) - torch.eye(3)
    c = make_attack("pgd").row_disparity(logits(msgs), torch.ones(8, 3, dtype=torch.bool) & ~att)
    beta = float(c.median())  # about half the rows are gated off
    attack = make_attack("pgd", epsilon=0.5, steps=4, beta=beta)
    batch = attack.perturb(msgs, att, logits, comm)
    assert attack.last_attacked_rows is not None and 0 < int(attack.last_attacked_rows.sum()) < 8
    for b in range(8):
        alone = make_attack("pgd", epsilon=0.5, steps=4, beta=beta)
        torch.testing.assert_close(batch[b], alone.perturb(msgs[b : b + 1], att[b : b + 1], logits, comm[b : b + 1])[0])
