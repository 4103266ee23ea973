"""The ``campaign``, ``checkpoints`` and ``reproduce`` subcommands of ``trustcomm`` (registered by
:func:`add_subcommands` from :mod:`sb3_trustcomm.experiment.cli`)::

    trustcomm campaign run    --spec experiments/paper/campaign.yml [--worker-id 1] [--max-cells 2] [--no-wait]
    trustcomm campaign status --spec experiments/paper/campaign.yml [--json]
    trustcomm campaign report --spec experiments/paper/campaign.yml [--out DIR]
    trustcomm checkpoints add RUN_DIR [--root checkpoints] [--dest REL] [--eval EVAL_JSON]
    trustcomm checkpoints verify [--root checkpoints]
    trustcomm reproduce --quick [--root checkpoints] [--n-episodes 20] [--out reproduce_output]
    trustcomm reproduce --full  [--spec experiments/paper/campaign.yml]

Every verb checks the spec first (env ids, zoo entries, ``out``, the ``retrain.init_from`` checkpoints); ``status`` and
``report`` only read (no ``campaign.db``, schema or study is created). Start as many ``campaign run`` processes as
there are cores (each ``--threads 1``), on one machine or several that share the storage and the spec's ``out``
folder; each takes the next open cell.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
from typing import Any

__all__ = ["add_subcommands"]

DEFAULT_SPEC = "experiments/paper/campaign.yml"


def _checked_spec(args: argparse.Namespace, parser: argparse.ArgumentParser) -> Any:
    """``--spec`` loaded and checked against the registries and the shipped checkpoints (:func:`check_spec`): a bad
    env id, zoo entry, ``out`` or ``retrain.init_from`` checkpoint ends as one error naming it, before any work."""
    from sb3_trustcomm.experiment.campaign.manifest import ManifestError
    from sb3_trustcomm.experiment.campaign.spec import check_spec, load_spec

    spec = load_spec(args.spec)
    try:
        check_spec(spec)
    except ManifestError as e:
        parser.error(f"{args.spec}: retrain.init_from: {e}")
    return spec


def _campaign_run(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from sb3_trustcomm.experiment.campaign.worker import run_worker

    spec = _checked_spec(args, parser)
    counts = run_worker(spec, worker_id=args.worker_id, max_cells=args.max_cells, poll_s=args.poll, wait=not args.no_wait)
    print(f"campaign {spec.name}: {counts}")
    return 0


def _campaign_status(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from sb3_trustcomm.experiment.campaign.worker import format_status, status

    st = status(_checked_spec(args, parser))  # read-only: no storage, study or folder is created
    print(json.dumps(st, indent=2, default=str) if args.json else format_status(st))
    return 0


def _campaign_report(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from sb3_trustcomm.experiment.campaign.manifest import ManifestError
    from sb3_trustcomm.experiment.campaign.report import collect_cells, shipped_records, write_report

    spec = _checked_spec(args, parser)
    if args.shipped is not None:
        try:
            records = shipped_records(spec, args.shipped)
        except ManifestError as e:
            parser.error(str(e))
        if not records:
            parser.error(f"campaign {spec.name}: none of its {len(spec.cells())} cells ships an eval.json in {args.shipped}")
        evaluated = {(r["env"], r["method"], r["seed"]) for r in records}
        note = (f"From `trustcomm campaign report --spec {args.spec} --shipped {args.shipped}`: the shipped eval JSONs "
                f"of {len(evaluated)} of the spec's {len(spec.cells())} cells.")  # fmt: skip
        out = args.out or Path(spec.out) / "report_shipped"
    else:
        records = collect_cells(spec)
        if not records:
            parser.error(f"campaign {spec.name}: no finished stage under {spec.out} yet")
        note, out = f"From `trustcomm campaign report --spec {args.spec}`.", args.out or Path(spec.out) / "report"
    path = write_report(records, out, note=note)
    print(path.read_text())
    print(f"report: {path}")
    return 0


def _checkpoints_add(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from sb3_trustcomm.experiment.campaign.manifest import ManifestError, add_run

    try:
        entry = add_run(
            args.run_dir,
            root=args.root,
            dest=args.dest,
            eval_json=args.eval,
            command=args.command,
            slim=not args.keep_optimizer,
        )
    except ManifestError as e:
        parser.error(str(e))
    print(json.dumps(entry, indent=2))
    return 0


def _checkpoints_verify(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from sb3_trustcomm.experiment.campaign.manifest import ManifestError, load_manifest

    try:
        entries = load_manifest(args.root, verify=True)
    except ManifestError as e:
        parser.error(str(e))
    print(f"{args.root}/manifest.json: {len(entries)} checkpoints, every sha256 matches")
    return 0


def _positive_float(value: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        v = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds > 0, got {value!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError(f"expected a finite number of seconds > 0, got {value!r}")
    return v


def _reproduce(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from sb3_trustcomm.experiment.campaign.manifest import ManifestError
    from sb3_trustcomm.experiment.campaign.reproduce import reproduce_full, reproduce_quick
    from sb3_trustcomm.experiment.cli_checks import _check_output_dir, _unique

    _unique(parser, "--seeds", args.seeds)  # before the checkpoints are read: the checks cost nothing
    if args.out is not None:
        _check_output_dir(parser, "--out", args.out)
    try:
        if args.full:
            spec = _checked_spec(argparse.Namespace(spec=args.spec), parser)
            if args.out is None:
                _check_output_dir(parser, "--out", Path(spec.out) / "report")
            reproduce_full(args.spec, args.out)
        else:
            reproduce_quick(args.root, args.out or "reproduce_output", n_episodes=args.n_episodes, seeds=tuple(args.seeds),
                            jobs=args.jobs, budget_s=args.budget_s, n_envs=args.n_envs)  # fmt: skip
    except ManifestError as e:
        parser.error(str(e))
    return 0


def add_subcommands(sub: Any, positive_int: Any, nonneg_int: Any) -> None:
    """Register ``campaign``, ``checkpoints`` and ``reproduce`` on the ``trustcomm`` subparsers ``sub``."""
    p = sub.add_parser("campaign", help="the paper's grid as one Optuna study: run workers, status, report")
    csub = p.add_subparsers(dest="campaign_command", required=True, metavar="{run,status,report}")
    q = csub.add_parser("run", help="work on the campaign: take open cells until none is left")
    q.add_argument("--spec", default=DEFAULT_SPEC)
    q.add_argument("--worker-id", type=nonneg_int, default=0, help="seeds this worker's grid shuffle")
    q.add_argument("--max-cells", type=positive_int, help="stop after this many cells")
    q.add_argument("--no-wait", action="store_true", help="exit when no cell is open (do not wait on running ones)")
    q.add_argument("--poll", type=float, default=5.0, help="seconds between looks while others' cells run")
    q.set_defaults(func=_campaign_run)
    q = csub.add_parser("status", help="done / running / queued / open / failed cells and the estimated time left")
    q.add_argument("--spec", default=DEFAULT_SPEC)
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=_campaign_status)
    q = csub.add_parser("report", help="tables (mean ± std over seeds, bootstrap differences) and figures")
    q.add_argument("--spec", default=DEFAULT_SPEC)
    q.add_argument("--out", help="folder (default <out>/report, or <out>/report_shipped with --shipped)")
    q.add_argument(
        "--shipped",
        nargs="?",
        const="checkpoints",
        metavar="ROOT",
        help="report the spec's cells from the shipped checkpoints (default ROOT: checkpoints) instead of <out>",
    )
    q.set_defaults(func=_campaign_report)

    p = sub.add_parser("checkpoints", help="shipped checkpoints: add a finished run, verify checkpoints/manifest.json")
    csub = p.add_subparsers(dest="checkpoints_command", required=True, metavar="{add,verify}")
    q = csub.add_parser("add", help="copy a finished run folder into checkpoints/ and list it in the manifest")
    q.add_argument("run_dir")
    q.add_argument("--root", default="checkpoints")
    q.add_argument("--dest", help="folder below --root (default <env>/<method>/s<seed>/<run folder name>)")
    q.add_argument("--eval", help="eval JSON to ship with it (default <run>/eval.json or the cell's stage JSON)")
    q.add_argument("--command", help="command that produced the run (default: from run.json / cell.json)")
    q.add_argument("--keep-optimizer", action="store_true", help="ship the optimizer moments too (3x the size)")
    q.set_defaults(func=_checkpoints_add)
    q = csub.add_parser("verify", help="check every sha256 and the 60 MB limit")
    q.add_argument("--root", default="checkpoints")
    q.set_defaults(func=_checkpoints_verify)

    p = sub.add_parser("reproduce", help="re-evaluate the shipped checkpoints (--quick) or rerun the grid (--full)")
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--quick", action="store_true", help="re-evaluate every shipped checkpoint, regenerate tables")
    mode.add_argument("--full", action="store_true", help="rerun the campaign of --spec, then its report")
    p.add_argument("--root", default="checkpoints")
    p.add_argument("--spec", default=DEFAULT_SPEC)
    p.add_argument("--n-episodes", type=positive_int, help="--quick: episodes per seed and condition "
                   "(default: as many, 5-20, as fit --budget-s, estimated from the shipped wall times)")  # fmt: skip
    p.add_argument("--budget-s", type=_positive_float, default=780.0, help="--quick: evaluation wall time to aim at (s)")
    p.add_argument("--seeds", type=nonneg_int, nargs="+", default=[0], help="--quick: evaluation seeds")
    p.add_argument("--jobs", type=positive_int, default=os.cpu_count() or 1, help="--quick: checkpoints evaluated in parallel")
    p.add_argument("--n-envs", type=positive_int, default=None, help="--quick: envs stepped in lockstep per seed block "
                   "(the same episodes, batched policy and attack; default: all of a block's episodes; "
                   "1 = one episode at a time)")  # fmt: skip
    p.add_argument("--out", help="report folder (default reproduce_output, or <out>/report for --full)")
    p.set_defaults(func=_reproduce)
