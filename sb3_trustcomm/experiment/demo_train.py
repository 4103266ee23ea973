"""``make demo-train`` / ``trustcomm demo --train``: the paper's protocol in miniature, trained from scratch on embedded
defaults (``make demo`` evaluates the shipped checkpoints instead: :mod:`sb3_trustcomm.experiment.demo`).

1. train TrustCommPPO + TrustCommPolicy on 4-agent ``TrustComm/Intersection-v1`` (agent 0 is the attacker) for
   ``DEMO_TIMESTEPS`` steps; the :class:`~sb3_trustcomm.callbacks.AttackCallback` switches PGD on at the first rollout
   boundary at or after step 4000 (4 envs x 256 steps per rollout: step 4096);
2. evaluate the trained model zero-shot, clean and under PGD, on the same episodes (``DEMO_EPISODES`` each);
3. plot the learning curve with the attack start dashed (Fig. 5) and render one attacked episode as a GIF with the
   communication links and trust scores (Fig. 6);
4. print where everything is and how long each stage took.

The budget is sized for a couple of CPU cores (a few minutes): expect a barely trained policy, not the paper's
numbers. The outputs are the real pipeline, the numbers are whatever this budget gives.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path
from typing import Any

__all__ = ["DEMO_ENTRY", "DEMO_ENV", "run_training_demo"]

DEMO_ENV = "TrustComm/Intersection-v1"
DEMO_TIMESTEPS = 6144
DEMO_EPISODES = 10
# beta (eq. 2) is 0 here, not the zoo configs' 0.3: a policy trained for a few thousand steps is never "decisive"
# (measured: c = max pi - min pi stays below 0.05), so with any beta >= 0.05 PGD would never fire in the demo.
DEMO_ATTACK: dict[str, Any] = {"name": "pgd", "epsilon": 0.5, "alpha": 0.1, "steps": 5, "beta": 0.0}

#: the zoo entry the demo trains (same keys as zoo_configs/trustcomm_ppo.yml)
DEMO_ENTRY: dict[str, Any] = {
    "policy": "TrustCommPolicy",
    "n_timesteps": float(DEMO_TIMESTEPS),
    "n_envs": 4,
    "n_steps": 256,
    "batch_size": 256,
    "n_epochs": 5,
    "learning_rate": 5e-4,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "ent_coef": 0.01,
    "tom_coef": 0.1,
    "trust_coef": 0.1,
    "recon_coef": 0.1,
    "policy_kwargs": {"msg_dim": 16, "eta_trust": 0.5},
    "env_kwargs": {"config": {"n_agents": 4, "attackers": [0]}},
    "callback": [{"sb3_trustcomm.callbacks.AttackCallback": {"start_timestep": 4000, "attack": DEMO_ATTACK}}],
}


def run_training_demo(
    out_dir: str = "demo_output",
    n_timesteps: int | None = None,
    n_episodes: int | None = None,
    seed: int = 0,
    env_id: str | None = None,
    progress_bar: bool = False,
) -> dict[str, Any]:
    """Run the training demo (see the module docstring); returns a summary dict (also written to ``<out>/summary.json``)."""
    from sb3_trustcomm.config import parse_attack_spec, validate_entry
    from sb3_trustcomm.evaluation import EvaluationResult, format_table
    from sb3_trustcomm.experiment.demo import finish, stage_done
    from sb3_trustcomm.experiment.figures import plot_learning_curves
    from sb3_trustcomm.experiment.render import render_episode
    from sb3_trustcomm.experiment.report import write_report
    from sb3_trustcomm.experiment.training import evaluate_model, train
    from sb3_trustcomm.io import atomic_write_json

    env_id = env_id or DEMO_ENV
    total = int(n_timesteps or DEMO_TIMESTEPS)
    episodes = int(n_episodes or DEMO_EPISODES)
    out = Path(out_dir)
    run_dir = out / "run"
    timings: dict[str, float] = {}
    t_all = time.perf_counter()
    entry = copy.deepcopy(DEMO_ENTRY)
    entry["n_timesteps"] = float(total)
    cfg = validate_entry(entry, env_id, "sb3_trustcomm/experiment/demo.py:DEMO_ENTRY", "ppo")
    print(f"[demo] training {cfg.method} ({cfg.learner}) on {env_id} for {total} steps, attack {cfg.attack.label()} from step "
          f"{cfg.attack_start}, {cfg.n_envs} envs", flush=True)  # fmt: skip

    t0 = time.perf_counter()
    model = train(cfg, run_dir, seed=seed, total_timesteps=total, checkpoint_freq=2048, progress_bar=progress_bar, force=True)
    stage_done("train", timings, t0)

    t0 = time.perf_counter()
    attack = parse_attack_spec(DEMO_ATTACK, "demo")
    results = evaluate_model(model, env_id, [None, attack], episodes, [seed + 1000], cfg.env_kwargs)
    payload = {
        "model": str(run_dir / "model.zip"),
        "env_id": env_id,
        "method": cfg.method,
        "n_episodes": episodes,
        "seeds": [seed + 1000],
        "env_kwargs": cfg.env_kwargs,
        "results": results,
    }
    atomic_write_json(out / "eval.json", payload)
    print(format_table([EvaluationResult.from_dict(r) for r in results]))
    stage_done("evaluate", timings, t0)

    t0 = time.perf_counter()
    curve = plot_learning_curves({"TrustComm": run_dir}, out / "learning_curve.png", "success", cfg.attack_start)
    plot_learning_curves({"TrustComm": run_dir}, out / "learning_curve_return.png", "return", cfg.attack_start)
    gif = render_episode(
        model, env_id, out / "render", attack=attack, seed=seed + 2000, env_config=cfg.env_kwargs.get("config"), max_steps=80
    )
    report = write_report([run_dir, out / "eval.json"], out / "report")
    stage_done("plots + gif", timings, t0)
    timings["total"] = time.perf_counter() - t_all

    summary = {
        "env_id": env_id,
        "timesteps": int(model.num_timesteps),
        "clean_success": results[0]["success_rate_mean"],
        "attacked_success": results[1]["success_rate_mean"],
        "timings_s": timings,
        "outputs": {
            "run": str(run_dir),
            "model": str(run_dir / "model.zip"),
            "eval": str(out / "eval.json"),
            "learning_curve": str(curve),
            "gif": str(gif),
            "trust_heatmap": str(out / "render" / "trust_heatmap.png"),
            "report": str(report),
        },
    }
    return finish(out, summary, extra=f"  (tensorboard --logdir {run_dir})")
