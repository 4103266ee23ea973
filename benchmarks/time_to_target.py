"""Time to the operating point: wall time and env steps until greedy clean success reaches 97 % and 99 %, per
scenario x method x recipe (:mod:`sb3_trustcomm.config.recipes`), recipes side by side in one run on one core.

Usage::

    # train each recipe in turn (one process, one thread), evaluating every --eval-freq steps on stopping episodes
    .venv/bin/python benchmarks/time_to_target.py --env TrustComm/Intersection-v1 --method magic \\
        --recipes baseline operating_point --budget 2000000 --out runs/time_to_target

    # read finished or running campaign cells instead (their pretrain/ceiling.json and progress.csv)
    .venv/bin/python benchmarks/time_to_target.py --runs runs/operating_point/recipe-*/TrustComm-*/*/s*/pretrain

The base entry of a method is ``experiments/operating_point/<method>_base.yml`` (``--base`` to change it): the method's
policy, its auxiliary-loss weights and the env config, with no learner keys, so every recipe trains the same
network family on the same env and only the recipe differs. Evaluations: ``--eval-episodes`` greedy clean episodes
on the blocks of ``--eval-seeds`` (the stopping episodes, never the test episodes of a table). ``wall_s`` is the
training's own clock at the evaluation (``time/time_elapsed`` of SB3's logger) minus the time spent evaluating, so
it is the learner's time alone; a target never reached within the budget prints ``-`` and the best success seen.
"""

from __future__ import annotations

import argparse
import csv
import glob
import json
import sys
import time
from pathlib import Path
from typing import Any

TARGETS = (0.97, 0.99)


def first_reaching(evals: list[dict[str, Any]], target: float) -> dict[str, Any] | None:
    """The first evaluation with ``success >= target`` (evaluations in timestep order), or None."""
    for e in sorted(evals, key=lambda e: e["timesteps"]):
        if e["success"] >= target:
            return e
    return None


def read_curve(progress_csv: Path) -> list[tuple[int, float]]:
    """``(timesteps, time_elapsed)`` of every logged row of a ``progress.csv`` ([] without the file)."""
    if not progress_csv.is_file():
        return []
    with open(progress_csv) as f:
        return [
            (int(float(r["time/total_timesteps"])), float(r["time/time_elapsed"]))
            for r in csv.DictReader(f)
            if r.get("time/total_timesteps") and r.get("time/time_elapsed")
        ]


def attach_wall(evals: list[dict[str, Any]], progress_csv: Path) -> list[dict[str, Any]]:
    """Each evaluation with ``train_wall_s``: the logger's elapsed time at its timestep minus earlier evaluations."""
    rows = read_curve(progress_csv)
    out, spent = [], 0.0
    for e in sorted(evals, key=lambda e: e["timesteps"]):
        before = [t for n, t in rows if n <= e["timesteps"]]
        wall = (max(before) - spent) if before else float("nan")
        spent += float(e.get("wall_s", 0.0))
        out.append({**e, "train_wall_s": wall})
    return out


def first_stage(run_dir: Path) -> tuple[int, float] | None:
    """``(env steps, learner wall s)`` of the whole first stage a warm-started run (``run.json``'s ``init_from``)
    started from, read from the files ``evaluate_cells.sh`` copies beside its model (``<tag>.model.zip`` ->
    ``<tag>.progress.csv``, ``<tag>.ceiling.json``); None for a run that was not warm-started.

    :raises FileNotFoundError: warm-started, but the first stage's curve is not beside its model
    """
    meta = run_dir / "run.json"
    init = json.loads(meta.read_text()).get("init_from") if meta.is_file() else None
    if not init:
        return None
    tag = str(init).removesuffix(".zip").removesuffix(".model")
    progress, ceiling = Path(f"{tag}.progress.csv"), Path(f"{tag}.ceiling.json")
    if not progress.is_file():
        raise FileNotFoundError(f"{run_dir} starts from {init}, but its first stage's curve {progress} is missing")
    rows = read_curve(progress)
    evals = json.loads(ceiling.read_text()).get("evals") or [] if ceiling.is_file() else []
    return max(n for n, _ in rows), max(t for _, t in rows) - sum(float(e.get("wall_s", 0.0)) for e in evals)


def summarise(label: str, run_dir: Path) -> dict[str, Any]:
    """One row: the first evaluation at each target. A warm-started run counts its first stage's whole budget too
    (steps and wall), since that is what it took to get there; the row says ``first + second``."""
    state = json.loads((run_dir / "ceiling.json").read_text())
    evals = attach_wall(state.get("evals") or [], run_dir / "progress.csv")
    base = first_stage(run_dir)
    steps0, wall0 = base if base is not None else (0, 0.0)
    row: dict[str, Any] = {"run": label, "evals": len(evals), "best": max((e["success"] for e in evals), default=None)}
    if base is not None:
        row["run"] = f"{label} (first stage {steps0:,} steps + second)"
    row["last_timesteps"] = steps0 + (evals[-1]["timesteps"] if evals else 0)
    for target in TARGETS:
        hit = first_reaching(evals, target)
        row[f"steps_{target:.2f}"] = steps0 + hit["timesteps"] if hit else None
        row[f"wall_{target:.2f}"] = wall0 + hit["train_wall_s"] if hit else None
    return row


def print_table(rows: list[dict[str, Any]]) -> None:
    head = ["run", "evals", "steps to 97 %", "wall s to 97 %", "steps to 99 %", "wall s to 99 %", "best (at steps)"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in rows:
        cells = [r["run"], str(r["evals"])]
        for t in TARGETS:
            steps, wall = r[f"steps_{t:.2f}"], r[f"wall_{t:.2f}"]
            cells += [f"{steps:,}" if steps else "-", f"{wall:.0f}" if wall else "-"]
        best = r["best"]
        cells.append("-" if best is None else f"{100 * best:.1f} % (<= {r['last_timesteps']:,})")
        print("| " + " | ".join(cells) + " |")


def train_recipe(args: argparse.Namespace, recipe: str) -> Path:
    """Train ``recipe`` on the base entry with a recording :class:`CeilingStopCallback`; returns the run folder."""
    import torch

    from sb3_trustcomm.config import load_zoo_file, validate_entry
    from sb3_trustcomm.config.recipes import RECIPES
    from sb3_trustcomm.experiment.campaign.cells import CeilingStopCallback
    from sb3_trustcomm.experiment.training import read_latest_checkpoint, train

    torch.set_num_threads(1)
    base_path = args.base or f"experiments/operating_point/{args.method}_base.yml"
    data = load_zoo_file(base_path)
    entry = dict(data.get(args.env) or data["default"])
    learner_keys = set(RECIPES[recipe].entry()) - {"policy_kwargs"}
    entry = {k: v for k, v in entry.items() if k not in learner_keys}
    entry.update(recipe=recipe, n_timesteps=float(args.budget), backend=args.backend)
    cfg = validate_entry(entry, args.env, base_path, "ppo")
    run_dir = Path(args.out) / args.env.replace("/", "-") / args.method / recipe / f"s{args.seed}"
    resume = read_latest_checkpoint(run_dir / "checkpoints") is not None and (run_dir / "run.json").is_file()
    stopper = CeilingStopCallback(
        cfg, args.stop_at, args.eval_freq, args.eval_episodes, args.eval_seeds, run_dir / "ceiling.json",
        n_envs=args.eval_episodes,
    )  # fmt: skip
    t0 = time.perf_counter()
    train(
        cfg,
        run_dir,
        seed=args.seed,
        checkpoint_freq=args.eval_freq,
        resume=resume,
        force=not resume,
        extra_callbacks=[stopper],
    )
    print(f"[time_to_target] {recipe}: trained in {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    return run_dir


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", nargs="+", help="read these pretrain run folders (globs) instead of training")
    p.add_argument("--env", default="TrustComm/Intersection-v1")
    p.add_argument("--method", default="magic")
    p.add_argument(
        "--base", help="zoo file with the method's base entry (default experiments/operating_point/<method>_base.yml)"
    )
    p.add_argument("--recipes", nargs="+", default=["baseline", "operating_point"])
    p.add_argument("--budget", type=int, default=2_000_000)
    p.add_argument("--eval-freq", type=int, default=200_000)
    p.add_argument("--eval-episodes", type=int, default=50)
    p.add_argument("--eval-seeds", type=int, nargs="+", default=[1000, 1001, 1002, 1003])
    p.add_argument("--stop-at", type=float, default=0.99, help="stop a recipe once it reaches this success")
    p.add_argument("--backend", default="batched", choices=["batched", "highway-env"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="runs/time_to_target")
    args = p.parse_args(argv)

    if args.runs:
        dirs = sorted({Path(d) for pattern in args.runs for d in glob.glob(pattern)})
        missing = [d for d in dirs if not (d / "ceiling.json").is_file()]
        if not dirs or len(missing) == len(dirs):
            p.error(f"no ceiling.json in {[str(d) for d in missing] or args.runs}")
        for d in missing:  # a cell not evaluated yet (its first evaluation writes ceiling.json)
            print(f"skipped {d}: no evaluation yet (no ceiling.json)", file=sys.stderr)
        dirs = [d for d in dirs if d not in missing]
        try:
            rows = [summarise(str(d), d) for d in dirs]
        except FileNotFoundError as e:
            p.error(str(e))
    else:
        from sb3_trustcomm.config.recipes import RECIPES

        unknown = [r for r in args.recipes if r not in RECIPES]
        if unknown:
            p.error(f"unknown recipe(s) {unknown}; known: {sorted(RECIPES)}")
        rows = [summarise(f"{args.env} {args.method} {r}", train_recipe(args, r)) for r in args.recipes]
    print_table(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
