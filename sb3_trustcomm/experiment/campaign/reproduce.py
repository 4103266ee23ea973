"""``trustcomm reproduce``: check the shipped numbers without training (``--quick``) or rerun the grid (``--full``).

``--quick`` verifies ``checkpoints/manifest.json`` (every sha256; a corrupt file is refused by name), re-evaluates
every shipped model clean and under the attacks its shipped eval JSON lists (the same attacker counts), with fewer
episodes than the campaign (stated at the top of the report: by default as many, up to 20, as fit a wall-time budget
estimated from the shipped evaluations' own wall times, :func:`plan_episodes`), and regenerates the campaign tables
and figures from those evaluations plus the shipped learning curves. The re-evaluated and the shipped clean success
sit side by side.
``--full`` runs the campaign of the spec (``trustcomm campaign run``) and writes its report.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from sb3_trustcomm.experiment.campaign.manifest import entry_env_kwargs, load_manifest
from sb3_trustcomm.io import atomic_write_json

__all__ = ["QUICK_BUDGET_S", "QUICK_EPISODES", "episode_costs", "plan_episodes", "reproduce_full", "reproduce_quick"]

QUICK_EPISODES = 20  # most episodes per seed and condition --quick plays
QUICK_MIN_EPISODES = 5  # fewest it plays, whatever the budget says
QUICK_BUDGET_S = 780.0  # 13 min of evaluation: the 15 min less verification, start-up and the report
DEFAULT_EPISODE_S = 1.0  # seconds per episode and condition assumed for a checkpoint shipped without eval.json
STAGE_OF = {"pretrain": "zero_shot", "train": "zero_shot", "retrain": "retrain_eval"}


def _conditions(shipped: dict[str, Any] | None) -> list[tuple[str | None, dict[str, Any] | None, int]]:
    """(label, attack, n_attackers) of every row of a shipped eval JSON; clean + PGD when there is none.

    The attack is the row's ``{"name", "params"}`` record (``MessageAttack.spec()``), rebuilt by ``make_attack``.
    """
    if not shipped:
        return [("clean", None, 1), ("pgd", {"name": "pgd"}, 1)]
    out = []
    for row in shipped["results"]:
        if row.get("not_applicable"):  # an attack the method has no modules for (see cells._eval_stage)
            continue
        attack = row.get("attack")
        label = row.get("attack_label") or row.get("label") or "clean"
        n = int(row.get("n_attackers_requested") or row.get("n_attackers") or 1)
        out.append((label, attack, n))
    return out


def episode_costs(root: str | Path, entries: list[dict[str, Any]]) -> list[float]:
    """Seconds per episode (all conditions together) of every entry, read from its shipped eval JSON: each row's
    ``wall_time_s`` over the episodes it played. Rows measured on a loaded machine make the estimate conservative."""
    costs = []
    for entry in entries:
        path = Path(root) / Path(entry["path"]).parent / "eval.json"
        shipped = json.loads(path.read_text()) if path.is_file() else None
        if not shipped:
            costs.append(DEFAULT_EPISODE_S * len(_conditions(None)))
            continue
        n_seeds = max(1, len(shipped.get("seeds") or [0]))
        total = 0.0
        for row in shipped["results"]:
            if row.get("not_applicable"):
                continue
            played = max(1, int(row.get("n_episodes") or shipped.get("n_episodes") or 1) * n_seeds)
            total += float(row.get("wall_time_s") or DEFAULT_EPISODE_S * played) / played
        costs.append(total)
    return costs


def plan_episodes(costs: list[float], budget_s: float, jobs: int, n_seeds: int) -> tuple[int, float]:
    """Episodes per seed and condition that fit ``budget_s`` on ``jobs`` processes, and the estimated wall time.

    ``E`` is bounded by the total (``E * n_seeds * sum(costs) / jobs``) and by the dearest single checkpoint (one
    process runs it alone); then clamped to ``[QUICK_MIN_EPISODES, QUICK_EPISODES]``, so the estimate can exceed the
    budget only at the floor."""
    if not costs:
        return QUICK_EPISODES, 0.0
    per_episode = n_seeds * max(sum(costs) / max(1, jobs), max(costs))
    e = int(budget_s // per_episode) if per_episode > 0 else QUICK_EPISODES
    e = min(QUICK_EPISODES, max(QUICK_MIN_EPISODES, e))
    return e, e * per_episode


def _evaluate_entry(
    root: str, entry: dict[str, Any], n_episodes: int, seeds: tuple[int, ...], n_envs: int = 1
) -> tuple[dict, list]:
    """Re-evaluate one shipped checkpoint: its campaign record and the (shipped, re-evaluated) comparison rows.

    Module-level so that a process pool can run it."""
    from sb3_trustcomm.evaluation import evaluate
    from sb3_trustcomm.experiment.training import load_model

    root_path = Path(root)
    model_path = root_path / entry["path"]
    folder = model_path.parent
    shipped = json.loads((folder / "eval.json").read_text()) if (folder / "eval.json").is_file() else None
    env_kwargs = entry_env_kwargs(root_path, entry)
    model = load_model(model_path)
    rows = []
    for label, attack, n in _conditions(shipped):
        result = evaluate(model, entry["env"], attack=attack, n_episodes=n_episodes, seeds=list(seeds),
                          env_kwargs=env_kwargs, n_attackers=n, label=label, n_envs=n_envs)  # fmt: skip
        rows.append({**result.to_dict(), "attack_label": label, "n_attackers_requested": n})
    stage = STAGE_OF.get(entry.get("stage", "train"), "zero_shot")
    from sb3_trustcomm.experiment.campaign.report import pretrain_summary

    # the pretraining summary belongs to the pretrained model; a re-trained one's done.json is its own stage's summary
    has_summary = stage == "zero_shot" and (folder / "done.json").is_file()
    pretrain = pretrain_summary(folder / "done.json", folder / "ceiling.json") if has_summary else None
    record = {"env": entry["env"], "method": entry["method"], "seed": entry["seed"], "stage": stage, "results": rows,
              "run_dir": str(folder) if stage == "retrain_eval" else None, "pretrain": pretrain}  # fmt: skip
    compare = []
    if shipped:
        old = {
            (r.get("attack_label"), r.get("n_attackers_requested", 1)): r.get("success_rate_mean") for r in shipped["results"]
        }
        for r in rows:
            compare.append((entry["path"], r["attack_label"], r["n_attackers_requested"],
                            old.get((r["attack_label"], r["n_attackers_requested"])), r["success_rate_mean"]))  # fmt: skip
    return record, compare


def _one_torch_thread() -> None:
    """Pool worker initializer: one torch thread per process (the CLI's default; more oversubscribes 2 cores)."""
    import torch

    torch.set_num_threads(1)


def reproduce_quick(
    root: str | Path = "checkpoints",
    out_dir: str | Path = "reproduce_output",
    n_episodes: int | None = None,
    seeds: tuple[int, ...] = (0,),
    log: Any = print,
    jobs: int = 1,
    budget_s: float = QUICK_BUDGET_S,
    n_envs: int | None = None,
) -> Path:
    """Re-evaluate every shipped checkpoint and write ``report.md`` + figures into ``out_dir``; returns the report.

    :param n_episodes: episodes per seed and condition; ``None``: as many as fit ``budget_s`` (:func:`plan_episodes`)
    :param jobs: checkpoints evaluated in parallel processes (one torch thread each); results are the same as with 1
    :param budget_s: the evaluation wall time ``n_episodes=None`` aims at
    :param n_envs: envs in lockstep per seed block (``evaluate(..., n_envs=...)``: the same episodes, faster);
        ``None``: every episode of a block at once. The episode plan is estimated from the shipped wall times, most
        of them measured one episode at a time, so it stays conservative. Deterministic conditions give the results
        of ``n_envs=1``; random attacks (gaussian) draw differently (``tests/test_vectorised_eval.py``).
    """
    from sb3_trustcomm.evaluation.vectorised import check_n_envs
    from sb3_trustcomm.experiment.campaign.report import write_report

    root = Path(root)
    t0 = time.perf_counter()
    entries = load_manifest(root, verify=True)
    log(f"manifest: {len(entries)} checkpoints verified (sha256) in {root}")
    costs = episode_costs(root, entries)
    jobs_used = max(1, min(jobs, len(entries)))
    if n_episodes is None:
        n_episodes, estimate = plan_episodes(costs, budget_s, jobs_used, len(seeds))
        plan = (f"{n_episodes} episodes per seed and condition, chosen to fit a {budget_s:.0f} s budget on {jobs_used} "
                f"process(es) (estimated {estimate:.0f} s from the shipped evaluations' wall times)")  # fmt: skip
    else:
        plan = f"{n_episodes} episodes per seed and condition (given)"
    n_envs = check_n_envs(n_episodes if n_envs is None else n_envs)
    log(f"plan: {plan}")
    outputs: list[tuple[dict, list]] = []
    if jobs > 1 and len(entries) > 1:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(
            min(jobs, len(entries)), mp_context=multiprocessing.get_context("spawn"), initializer=_one_torch_thread
        ) as pool:
            order = sorted(range(len(entries)), key=lambda i: -costs[i])  # dearest first: the pool ends together
            futures = {i: pool.submit(_evaluate_entry, str(root), entries[i], n_episodes, tuple(seeds), n_envs) for i in order}
            for entry, future in zip(entries, (futures[i] for i in range(len(entries))), strict=True):
                outputs.append(future.result())
                log(
                    f"  {entry['path']}: {len(outputs[-1][0]['results'])} conditions ({time.perf_counter() - t0:.0f} s so far)"
                )
    else:
        for entry in entries:
            outputs.append(_evaluate_entry(str(root), entry, n_episodes, tuple(seeds), n_envs))
            log(f"  {entry['path']}: {len(outputs[-1][0]['results'])} conditions ({time.perf_counter() - t0:.0f} s so far)")
    records = [{**r, "run_dir": Path(r["run_dir"]) if r["run_dir"] else None} for r, _ in outputs]
    compare = [row for _, rows in outputs for row in rows]
    wall = time.perf_counter() - t0
    lockstep = f", {n_envs} envs in lockstep per seed block" if n_envs > 1 else ""
    note = (f"`trustcomm reproduce --quick`: {len(entries)} shipped checkpoints re-evaluated with **{n_episodes} "
            f"episodes x {len(seeds)} seed(s) per condition** (the campaign uses more; see each shipped eval.json), "
            f"in {wall:.0f} s ({jobs_used} process(es)){lockstep}; {plan}.")  # fmt: skip
    if compare:
        lines = ["| checkpoint | condition | attackers | shipped success % | re-evaluated % |", "|---|---|---|---|---|"]
        pct = lambda v: "-" if v is None else f"{100 * v:.1f}"  # noqa: E731
        lines += [f"| {p} | {c} | {n} | {pct(a)} | {pct(b)} |" for p, c, n, a, b in compare]
        note += "\n\n## Shipped vs re-evaluated\n\n" + "\n".join(lines)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "evaluations.json", [{k: v for k, v in r.items() if k != "run_dir"} for r in records])
    path = write_report(records, out, note=note)
    log(note.splitlines()[0])
    log(f"report: {path}")
    return path


def reproduce_full(spec_path: str | Path, out_dir: str | Path | None = None, worker_id: int = 0, log: Any = print) -> Path:
    """Run (or join) the whole campaign of ``spec_path``, then write its report."""
    from sb3_trustcomm.experiment.campaign.report import collect_cells, write_report
    from sb3_trustcomm.experiment.campaign.spec import load_spec
    from sb3_trustcomm.experiment.campaign.worker import run_worker

    spec = load_spec(spec_path)
    counts = run_worker(spec, worker_id=worker_id, log=log)
    log(f"campaign {spec.name}: {counts}")
    return write_report(collect_cells(spec), out_dir or Path(spec.out) / "report")
