"""Plots and report tables from synthetic logs / JSON (no training)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import optuna

from sb3_trustcomm.experiment.figures import (
    plot_comm_graph,
    plot_learning_curves,
    plot_metric_vs_attackers,
    plot_optuna,
    plot_success_vs_attackers,
    plot_trust_heatmap,
)
from sb3_trustcomm.experiment.logs import read_monitor, read_progress
from sb3_trustcomm.experiment.report import results_markdown_table, write_report

HEADER = "time/total_timesteps,rollout/success_rate,rollout/ep_rew_mean\n"


def fake_run(root: Path, name: str, steps: list[int], success: list[float], attack_start: int = 4000) -> Path:
    run = root / name
    run.mkdir(parents=True)
    (run / "progress.csv").write_text(HEADER + "".join(f"{s},{v},{10 * v}\n" for s, v in zip(steps, success, strict=True)))
    (run / "run.json").write_text(
        json.dumps({"method": name, "env_id": "TrustComm/Intersection-v0", "attack_start": attack_start})
    )
    return run


def test_read_progress_merges_resume_segments(tmp_path: Path) -> None:
    run = fake_run(tmp_path, "r", [3072, 4096], [0.5, 0.6])
    (run / "progress.1.csv").write_text(HEADER + "1024,0.1,1\n2048,0.2,2\n3072,0.5,5\n")
    cols = read_progress(run)
    assert list(cols["time/total_timesteps"]) == [1024, 2048, 3072, 4096]
    assert list(cols["rollout/success_rate"]) == [0.1, 0.2, 0.5, 0.6]


def test_training_wall_s_counts_a_resumed_segment_once(tmp_path: Path) -> None:
    """A resumed segment continues ``time/time_elapsed`` (make_logger's offset): its wall time is its own part, not
    its end value again (the sum of the segments' ends double-counted every resumed run). A segment whose clock
    starts again (runs logged before the offset) adds all of its time; rows without a time are skipped."""
    from sb3_trustcomm.experiment.logs import training_wall_s

    head = "time/total_timesteps,time/time_elapsed\n"
    continued = tmp_path / "continued"
    continued.mkdir()
    (continued / "progress.1.csv").write_text(head + "1024,10\n2048,20\n")
    (continued / "progress.2.csv").write_text(head + "3072,31\n4096,40\n")
    (continued / "progress.csv").write_text(head + "5120,52\n6144,,\n7168,60\n")
    assert training_wall_s(continued) == 60.0  # 20 + (40 - 20) + (60 - 40)
    restarted = tmp_path / "restarted"
    restarted.mkdir()
    (restarted / "progress.1.csv").write_text(head + "1024,10\n2048,20\n")
    (restarted / "progress.csv").write_text(head + "3072,3\n4096,15\n")
    assert training_wall_s(restarted) == 35.0  # 20 + 15
    (restarted / "progress.csv").unlink()
    assert training_wall_s(restarted) == 20.0 and training_wall_s(tmp_path / "missing") == 0.0


def test_read_monitor(tmp_path: Path) -> None:
    mon = tmp_path / "monitor"
    mon.mkdir()
    (mon / "0.monitor.csv").write_text('#{"t_start": 100.0}\nr,l,t,is_success\n1.0,10,0.5,True\n2.0,20,1.5,False\n')
    cols = read_monitor(tmp_path)
    assert list(cols["timesteps"]) == [10, 30] and list(cols["is_success"]) == [1.0, 0.0]


def test_learning_curves_with_attack_start(tmp_path: Path) -> None:
    runs = {
        "TrustComm": [fake_run(tmp_path, f"tc{s}", [2048, 4096, 6144], [0.9, 0.95 - s / 10, 0.97]) for s in range(2)],
        "MAGIC": fake_run(tmp_path, "magic", [2048, 4096, 6144], [0.9, 0.4, 0.6]),
    }
    path = plot_learning_curves(runs, tmp_path / "out" / "fig5.png")
    assert path.stat().st_size > 5000


def test_trust_heatmap_and_comm_graph(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    per_sender = rng.uniform(size=(30, 4))
    assert plot_trust_heatmap(per_sender, tmp_path / "h1.png", attackers=[0], eta_trust=0.5).stat().st_size > 1000
    pairwise = rng.uniform(size=(30, 4, 4))
    assert plot_trust_heatmap(pairwise, tmp_path / "h2.png").stat().st_size > 1000
    pos = rng.uniform(-1, 1, size=(4, 2))
    adj = 1 - np.eye(4)
    path = plot_comm_graph(pos, adj, tmp_path / "g.png", trust=per_sender[0], blocked=per_sender[0] < 0.5, attackers=[0])
    assert path.stat().st_size > 1000


def test_trust_heatmap_greys_senders_nobody_hears(tmp_path: Path, monkeypatch) -> None:
    """A sender that has arrived (no receiver hears it) is drawn as missing, not as trust ~0."""
    import matplotlib.axes

    shown = {}
    real = matplotlib.axes.Axes.imshow

    def spy(self, data, *args, **kwargs):
        shown["data"], shown["cmap"] = np.asarray(data, dtype=float), kwargs["cmap"]
        return real(self, data, *args, **kwargs)

    monkeypatch.setattr(matplotlib.axes.Axes, "imshow", spy)
    trust = np.full((5, 3), 0.9)
    trust[3:, 2] = 0.0  # agent 2 arrived at step 3: the policy still outputs a (meaningless) trust
    heard = np.ones((5, 3), dtype=bool)
    heard[3:, 2] = False
    plot_trust_heatmap(trust, tmp_path / "h.png", heard=heard)
    assert np.isnan(shown["data"][2, 3:]).all() and np.isfinite(shown["data"][:2]).all()
    assert tuple(shown["cmap"].get_bad()[:3]) != tuple(shown["cmap"](0.0)[:3])


def test_success_vs_attackers(tmp_path: Path) -> None:
    data = {"TrustComm": [(1, 0.99, 0.01), (2, 0.97, 0.02), (3, 0.95, 0.03)], "IC3Net": [(1, 0.6, 0.1), (3, 0.1, 0.05)]}
    assert plot_success_vs_attackers(data, tmp_path / "fig7.png").stat().st_size > 1000
    assert plot_metric_vs_attackers(data, tmp_path / "ret.png", ylabel="team return").stat().st_size > 1000


def _result(label: str, success: float) -> dict:
    return {
        "label": label,
        "attack_label": label,
        "success_rate_mean": success,
        "success_rate_std": 0.01,
        "return_mean": 3.0,
        "collision_rate_mean": 1 - success,
        "attacked_fraction_mean": None if label == "clean" else 0.4,
        "detection": {"roc_auc": 0.9, "precision": 0.8, "recall": 0.7},
    }


def test_markdown_table() -> None:
    table = results_markdown_table({"results": [_result("clean", 0.99), _result("pgd", 0.5)]})
    lines = table.splitlines()
    assert len(lines) == 4 and "| pgd | 50.0 |" in lines[3] and "0.9" in lines[3]


def test_report_names_attacks_as_the_cli_takes_them_and_says_which_success_is_which(tmp_path: Path) -> None:
    row = {**_result("x", 0.5), "attack": {"name": "pgd", "params": {"epsilon": 0.5, "steps": 10}}}
    row.pop("attack_label", None)
    assert "| pgd:epsilon=0.5,steps=10 | 50.0 |" in results_markdown_table({"results": [row]})
    p = tmp_path / "eval.json"
    p.write_text(json.dumps({"method": "trustcomm", "env_id": "TrustComm/CommRelay-v0", "results": [row]}))
    text = write_report([fake_run(tmp_path, "trustcomm", [1024, 2048], [0.2, 0.4]), p], tmp_path / "rep").read_text()
    assert "training success % (last logged)" in text and "not an evaluation" in text
    assert "success %: evaluation episodes (greedy actions)" in text and "{'name'" not in text


def test_report_with_attacker_counts_and_study(tmp_path: Path) -> None:
    evals = []
    for n in (1, 2, 3):
        p = tmp_path / f"eval_{n}.json"
        payload = {"method": "trustcomm", "env_id": "TrustComm/Intersection8-v0", "n_episodes": 5, "seeds": [0],
                   "env_kwargs": {"config": {"attackers": list(range(n))}},
                   "results": [_result("clean", 0.99), _result("pgd", 1 - 0.1 * n)]}  # fmt: skip
        p.write_text(json.dumps(payload))
        evals.append(p)
    run = fake_run(tmp_path, "trustcomm", [1024, 2048], [0.2, 0.4])
    storage = str(tmp_path / "study.log")
    from sb3_trustcomm.experiment.storage import make_storage

    study = optuna.create_study(study_name="s", storage=make_storage(storage), sampler=optuna.samplers.RandomSampler(seed=0))
    study.optimize(lambda t: t.suggest_float("eta_trust", 0, 1) + 0.1 * t.suggest_float("lr", 0, 1), n_trials=6)
    report = write_report([run, *evals], tmp_path / "report", storage=storage, study_name="s")
    text = report.read_text()
    assert "success_vs_attackers.png" in text and "Optuna study `s`" in text and "| pgd | 70.0 |" in text
    for name in (
        "success_vs_attackers.png",
        "learning_curves_success.png",
        "optuna_s_history.png",
        "optuna_s_importances.png",
    ):
        assert (tmp_path / "report" / name).stat().st_size > 1000, name


def test_plot_optuna_with_pruned_and_intermediate(tmp_path: Path) -> None:
    study = optuna.create_study(pruner=optuna.pruners.MedianPruner(n_startup_trials=1))

    def objective(trial: optuna.Trial) -> float:
        x = trial.suggest_float("x", 0, 1)
        for step in range(3):
            trial.report(x * step, step)
            if trial.should_prune():
                raise optuna.TrialPruned()
        return x

    study.optimize(objective, n_trials=5)
    names = {p.name for p in plot_optuna(study, tmp_path)}
    assert {"optuna_history.png", "optuna_intermediate.png"} <= names


def test_render_episode_on_the_toy_env(tmp_path: Path) -> None:
    """No rgb frame on the toy env: the graph is drawn on the poses; PNG frames, GIF, heatmap and JSON are written."""
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_trustcomm import TrustCommPPO
    from sb3_trustcomm.experiment.render import render_episode

    env = make_vec_env("TrustComm/CommRelay-v0", n_envs=1, env_kwargs={"render_mode": None})
    model = TrustCommPPO("TrustCommPolicy", env, n_steps=64, batch_size=64, seed=0)
    gif = render_episode(
        model, "TrustComm/CommRelay-v0", tmp_path, attack="gaussian", env_config={"attackers": [1]}, max_steps=4
    )
    assert gif.name == "episode.gif" and gif.stat().st_size > 1000
    assert len(list(tmp_path.glob("frame_*.png"))) == 4
    episode = json.loads((tmp_path / "episode.json").read_text())
    assert episode["attackers"] == [1] and len(episode["trust"]) == 4
    assert (tmp_path / "trust_heatmap.png").is_file()
    assert model.policy.attack is None  # restored
