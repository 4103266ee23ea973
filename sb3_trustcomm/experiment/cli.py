"""The ``trustcomm`` command line (also ``python -m sb3_trustcomm``).

Subcommands::

    trustcomm train    --env TrustComm/Intersection-v1 --method trustcomm [--config zoo_configs/trustcomm_ppo.yml]
                       [--seed 0] [-n 20000] [--out runs/x] [--checkpoint-freq 4096] [--resume]
    trustcomm evaluate runs/x/model.zip [--attack pgd:epsilon=0.5,beta=0.3 ...] [--n-episodes 100] [--seeds 0 1 2]
                       [--attackers 0 | --n-attackers 1] [--out eval.json]
    trustcomm tune     [--study tuning/trustcomm_intersection.yml] [--storage study.db|study.log|postgresql://...]
    trustcomm report   runs/x results/eval.json ... --out report/
    trustcomm render   runs/x/model.zip --env TrustComm/Intersection-v1 --attack pgd --out render/
    trustcomm demo     [--out demo_output] [--checkpoints checkpoints] [--train]
    trustcomm campaign run|status|report --spec experiments/paper/campaign.yml   (see sb3_trustcomm.experiment.campaign.cli)
    trustcomm checkpoints add|verify      trustcomm reproduce --quick|--full

The run-folder layout and the resume semantics are documented in :mod:`sb3_trustcomm.experiment.training`, which holds the
Python API these subcommands call (``train``, ``evaluate_model``, ``load_model``).

Bad input (unknown env id, bad attack spec, config errors) ends as an argparse error naming the value, exit code 2,
before any expensive work or write. ``evaluate`` writes ``<run>/eval.json`` by default, except into a shipped
checkpoint folder (one a ``manifest.json`` above it lists): there it asks for ``--out`` and never overwrites a listed
file. It evaluates with the env kwargs of the run's config (``config.yml``, as rl-zoo does); when the eval JSON shipped
beside the model used another protocol (the campaign draws the attackers per episode, ``--n-attackers``), it says so
before the work, with the flags that give that protocol.
"""

from __future__ import annotations

import argparse
import copy
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sb3_trustcomm.config import (
    BACKENDS,
    LEARNERS,
    METHODS,
    AttackSpec,
    ConfigError,
    base_method,
    default_config_path,
    load_config,
    parse_attack_spec,
)
from sb3_trustcomm.experiment.cli_checks import _check_output_dir, _check_output_file, _unique
from sb3_trustcomm.experiment.run_folder import RunFolderError
from sb3_trustcomm.experiment.run_resolve import model_method, resolve_run
from sb3_trustcomm.experiment.training import (  # re-exported: the Python API behind the subcommands
    AtomicCheckpointCallback,
    CheckpointError,
    _json_write,
    evaluate_model,
    load_model,
    read_json_file,
    read_latest_checkpoint,
    read_vec_normalize,
    train,
)

__all__ = [
    "AtomicCheckpointCallback",
    "CheckpointError",
    "build_parser",
    "evaluate_model",
    "load_model",
    "main",
    "read_latest_checkpoint",
    "train",
]

DEFAULT_EVAL_ATTACKS = ("pgd", "gaussian", "nan")


# --------------------------------------------------------------------------------------------------------- utilities
def set_threads(n: int) -> None:
    """``torch.set_num_threads(n)`` (1 by default: ~5x faster SB3 on 2 cores than torch's default)."""
    import torch

    if n > 0:
        torch.set_num_threads(n)


def env_slug(env_id: str) -> str:
    """``TrustComm/Intersection-v0`` -> ``TrustComm-Intersection-v0`` (file-system friendly, like rl-zoo)."""
    return env_id.replace("/", "-")


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """``--help`` shows every flag's default (a ``None`` / ``False`` default says nothing and is left out)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        help_text = action.help or ""
        if action.default in (None, False, argparse.SUPPRESS) or "%(default)" in help_text or not action.option_strings:
            return help_text
        return f"{help_text} (default: %(default)s)"


def _read_meta(parser: argparse.ArgumentParser, path: Path, required: Sequence[str] = ()) -> dict[str, Any]:
    try:
        return read_json_file(path, "run metadata", required)
    except CheckpointError as exc:
        parser.error(str(exc))
        raise  # unreachable: parser.error exits


def _registered_env(value: str) -> str:
    """argparse type: a registered gymnasium env id."""
    import difflib

    import gymnasium as gym

    from sb3_trustcomm.config import _ensure_envs_registered

    _ensure_envs_registered()
    if value not in gym.registry:
        ours = [k for k in gym.registry if k.startswith("TrustComm/")]
        close = difflib.get_close_matches(value, ours or list(gym.registry), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise argparse.ArgumentTypeError(f"unknown env id {value!r}{hint} (registered: {', '.join(sorted(ours))})")
    return value


def _attack_arg(value: str, per_step: bool = False) -> AttackSpec:
    """argparse type: ``name``, ``name:key=value,key=value`` or ``name(key=value,...)``."""
    try:
        return parse_attack_spec(value, "--attack", "attack", per_step=per_step)
    except ConfigError as e:
        raise argparse.ArgumentTypeError(f"bad attack {value!r}: {e.key}={e.value!r}: {e.reason}") from e


def _step_attack_arg(value: str) -> AttackSpec:
    """argparse type of an attack attached to the policy (tune, render): no per-episode ensemble."""
    return _attack_arg(value, per_step=True)


def _positive_int(value: str) -> int:
    try:
        v = int(float(value))
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value!r}") from e
    if v < 1 or float(value) != v:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value!r}")
    return v


def _nonneg_int(value: str) -> int:
    try:
        v = int(value)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {value!r}") from e
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {value!r}")
    return v


def _check_resume_flags(parser: argparse.ArgumentParser, args: argparse.Namespace, meta: dict[str, Any]) -> None:
    """``--resume`` continues the run as its run.json / config.yml say: a flag that would change what is trained is
    an error naming it (it used to be ignored silently). ``-n`` may move the target, not below the last checkpoint."""
    from sb3_trustcomm.experiment.training import read_latest_checkpoint

    given = {
        "--env": args.env is not None and args.env != meta["env_id"],
        "-c/--config": args.config is not None,
        "--method": args.method is not None and args.method != meta.get("method"),
        "--seed": args.seed is not None and args.seed != meta["seed"],
        "--checkpoint-freq": args.checkpoint_freq is not None and args.checkpoint_freq != meta["checkpoint_freq"],
        "--init-from": args.init_from is not None,
        "--backend": args.backend is not None and args.backend != meta.get("backend"),
    }
    for flag, conflicts in given.items():
        if conflicts:
            parser.error(f"--resume continues {args.out} as its run.json says; {flag} cannot change it (drop {flag})")
    if args.n_timesteps is not None:
        latest = read_latest_checkpoint(Path(args.out) / "checkpoints")
        done = int(latest["num_timesteps"]) if latest else 0
        if args.n_timesteps < done:
            parser.error(f"--resume -n {args.n_timesteps}: below the run's last checkpoint ({done} timesteps)")


def _cmd_train(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    if args.resume and args.force:
        parser.error("--resume continues the run in --out, --force deletes it: give one of them")
    if args.resume:
        if args.out is None:
            parser.error("--resume needs --out RUN_DIR (the folder of the interrupted run)")
        run_json = Path(args.out) / "run.json"
        if not run_json.is_file():
            parser.error(f"--resume: {run_json} does not exist")
        meta = _read_meta(parser, run_json, ("env_id", "learner", "config", "seed", "n_timesteps", "checkpoint_freq"))
        _check_resume_flags(parser, args, meta)
        cfg = load_config(Path(args.out) / "config.yml", meta["env_id"], meta["learner"])
        cfg.source = meta["config"]
        seed, total, freq = meta["seed"], meta["n_timesteps"], meta["checkpoint_freq"]
        init_from = meta.get("init_from")
        if args.n_timesteps is not None and args.n_timesteps != total:  # extend (or finish sooner): recorded
            from sb3_trustcomm.io import atomic_write_json

            total = args.n_timesteps
            atomic_write_json(run_json, {**meta, "n_timesteps": total})
    else:
        if args.env is None:
            parser.error("train needs --env (or --resume --out RUN_DIR)")
        path = args.config or default_config_path(args.method or "trustcomm", args.algo)
        cfg = load_config(path, args.env, args.algo, backend=args.backend)  # --backend before the checks
        if args.method is not None and cfg.method != args.method:
            parser.error(f"--method {args.method!r} but {path} configures policy {cfg.policy!r} (method {cfg.method!r})")
        seed, total, freq = args.seed or 0, args.n_timesteps or cfg.n_timesteps, args.checkpoint_freq
        init_from = args.init_from
        if init_from is not None:
            init_path = Path(init_from)
            init_path = init_path / "model.zip" if init_path.is_dir() else init_path
            if not init_path.is_file():
                parser.error(f"--init-from {init_from!r} not found (give a model .zip or a run folder)")
            init_from = str(init_path)
    default_out = Path("runs") / f"{env_slug(cfg.env_id)}_{cfg.method}_{cfg.learner}_s{seed}"
    out = _check_output_dir(parser, "--out", args.out or default_out)
    t0 = time.perf_counter()
    model = train(
        cfg,
        out,
        seed=seed,
        total_timesteps=total,
        checkpoint_freq=freq,
        progress_bar=args.progress_bar,
        resume=args.resume,
        verbose=args.verbose,
        init_from=init_from,
        force=args.force,
        log_every_s=None if args.progress_bar else 60.0,  # plain lines where there is no bar (a log file)
    )
    wall = time.perf_counter() - t0
    print(f"trained {cfg.method}/{cfg.learner} on {cfg.env_id}: {model.num_timesteps} timesteps in {wall:.1f}s")
    print(f"model: {out / 'model.zip'}  logs: {out}  (tensorboard --logdir {out})")
    return 0


def _default_attacks(run_meta: dict[str, Any] | None) -> list[AttackSpec]:
    if run_meta and run_meta.get("attack"):
        return [parse_attack_spec(run_meta["attack"], "run.json", "attack")]
    return [parse_attack_spec("pgd", "<default>", "attack")]


def _policy_option(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` of ``--policy-option``: a number where VALUE reads as one, else the string."""
    from sb3_trustcomm.policies.policies import ACTING_OPTIONS

    key, sep, raw = text.partition("=")
    if not sep or not key or not raw:
        raise argparse.ArgumentTypeError(f"{text!r}: expected KEY=VALUE, e.g. sender_ablation=fallback")
    if key not in ACTING_OPTIONS:
        raise argparse.ArgumentTypeError(f"{key!r} is not an acting option; expected one of {list(ACTING_OPTIONS)}")
    try:
        return key, float(raw)
    except ValueError:
        return key, raw


def _check_batched_id(parser: argparse.ArgumentParser, env_id: str) -> None:
    from sb3_trustcomm.batched import BATCHED_ENV_IDS

    if env_id not in BATCHED_ENV_IDS:
        parser.error(f"--backend batched: {env_id!r} is not simulated by the batched backend ({list(BATCHED_ENV_IDS)})")


def _evaluate_out(parser: argparse.ArgumentParser, out: str | None, model_path: Path) -> Path:
    """``--out``, else ``<run>/eval.json``; never a file of a shipped checkpoint set unless asked: a folder that a
    ``manifest.json`` above it lists is refused as the default (the shipped eval.json's sha256 is in the manifest),
    and a file the manifest lists is refused even as ``--out``."""
    from sb3_trustcomm.experiment.campaign.manifest import listing_manifest

    if out is not None:
        listing = listing_manifest(out)
        if listing and listing[1]:
            parser.error(
                f"--out {out!r} is listed with its sha256 in {listing[0]}: write the evaluation elsewhere "
                "(`trustcomm checkpoints add RUN --eval FILE` ships a new one)"
            )
        return Path(out)
    default = model_path.parent / "eval.json"
    listing = listing_manifest(default)
    if listing:
        root = listing[0].parent.resolve()
        folder = model_path.parent.resolve()
        rel = folder.relative_to(root).as_posix().replace("/", "_") if folder.is_relative_to(root) else folder.name
        parser.error(
            f"{model_path.parent} is a shipped checkpoint folder (listed in {listing[0]}): evaluate writes into it only "
            f"when asked; pass --out PATH, e.g. --out eval_output/{rel}.json"
        )
    return default


def _note_beside_eval(run_dir: Path, env_kwargs: dict[str, Any] | None, n_attackers: int) -> None:
    """Say on stderr, before the work, when the evaluation shipped beside the model (``<run>/eval.json`` or the
    campaign stage's JSON) used other attackers or env kwargs than this one, and which flags give its protocol."""
    import json

    from sb3_trustcomm.experiment.run_resolve import beside_eval_json

    beside = beside_eval_json(run_dir)
    try:
        shipped = json.loads(beside.read_text()) if beside is not None else None
        if isinstance(shipped, dict) and isinstance(shipped.get("env_kwargs"), dict):
            _print_protocol_note(beside, shipped, env_kwargs, n_attackers)
    except (OSError, ValueError, TypeError, AttributeError):  # a note only: an odd eval JSON says nothing
        return


def _print_protocol_note(beside: Path, shipped: dict[str, Any], env_kwargs: dict[str, Any] | None, n_attackers: int) -> None:
    """The note of :func:`_note_beside_eval`, printed only when the protocols differ."""
    theirs, ours = dict(shipped["env_kwargs"].get("config") or {}), dict((env_kwargs or {}).get("config") or {})
    rows = [r for r in shipped.get("results") or [] if isinstance(r, dict)]
    counts = sorted({int(r.get("n_attackers_requested") or r.get("n_attackers") or 1) for r in rows}) or [1]
    drawn = "attackers" not in theirs
    same_attackers = (n_attackers in counts) if drawn else theirs["attackers"] == ours.get("attackers")
    rest_theirs = {k: v for k, v in theirs.items() if k != "attackers"}
    rest_ours = {k: v for k, v in ours.items() if k != "attackers"}
    if same_attackers and drawn == ("attackers" not in ours) and rest_theirs == rest_ours:
        return
    how = f"{'/'.join(map(str, counts))} attacker(s) drawn per episode" if drawn else f"attackers {theirs['attackers']}"
    mine = f"{n_attackers} drawn per episode" if "attackers" not in ours else f"attackers {ours['attackers']}"
    flags = [f"--n-attackers {counts[0]}" if drawn else f"--attackers {' '.join(map(str, theirs['attackers']))}"]
    if rest_theirs != rest_ours:
        flags.append(f"a -c config whose env_kwargs.config is {rest_theirs}")
    print(
        f"note: {beside} was evaluated with {how} (env_kwargs {shipped['env_kwargs']}); this evaluation, with the "
        f"run's config (or -c): {mine} (env_kwargs {env_kwargs or {}}). To evaluate as it was, add {' and '.join(flags)}",
        file=sys.stderr,
        flush=True,
    )


def _cmd_evaluate(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    _unique(parser, "--seeds", args.seeds)
    _unique(parser, "--attackers", args.attackers)
    _unique(parser, "--attack", [a.label() for a in args.attack or []])
    if args.backend == "batched" and args.env is not None:
        _check_batched_id(parser, args.env)  # before loading anything
    run = resolve_run(args.model, args.env, args.config)
    if run.error:
        parser.error(run.error)
    model_path, meta, env_id = run.model_path, run.meta, run.env_id
    out = _check_output_file(parser, "--out", _evaluate_out(parser, args.out, model_path))
    env_kwargs, n_attackers = run.env_kwargs, 1
    if args.attackers is not None and args.n_attackers is not None:
        parser.error("--attackers fixes the attacker indices, --n-attackers draws them per episode: give one of them")
    if args.attackers is not None:
        env_kwargs = copy.deepcopy(env_kwargs or {})
        env_kwargs.setdefault("config", {})["attackers"] = args.attackers
    if args.n_attackers is not None:
        from sb3_trustcomm.config.registry import env_default_config

        env_kwargs, n_attackers = copy.deepcopy(env_kwargs or {}), args.n_attackers
        (env_kwargs.get("config") or {}).pop("attackers", None)
        n_agents = (env_kwargs.get("config") or {}).get("n_agents") or (env_default_config(env_id) or {}).get("n_agents")
        if isinstance(n_agents, int) and n_attackers > n_agents:
            parser.error(f"--n-attackers {n_attackers}: more attackers than the {n_agents} agents of {env_id}")
    _note_beside_eval(model_path.parent, env_kwargs, n_attackers)
    if args.all_attacks:
        attacks: list[AttackSpec | None] = [None, *(parse_attack_spec(a) for a in DEFAULT_EVAL_ATTACKS)]
    else:
        # clean always runs first: `--attack none` / `--attack clean` asks for nothing more (not for clean twice)
        chosen = args.attack or _default_attacks(meta)
        attacks = [None, *(a for a in chosen if a is not None and a.name not in ("none", "clean"))]
    env_spec: Any = env_id
    if args.backend == "batched":
        from sb3_trustcomm.batched import batched_env_spec

        _check_batched_id(parser, env_id)
        env_spec = batched_env_spec(env_id)  # same episodes as highway-env's
    model = load_model(model_path, learner=run.learner)
    method = model_method(model)
    # bases compared: a record written before the complete-graph variants had keys of their own says "trustcomm"
    if meta and meta.get("method") and method and base_method(meta["method"]) != base_method(method):
        parser.error(
            f"{model_path} holds a {type(model.policy).__name__} (method {method!r}) but {run.meta_path} says method "
            f"{meta['method']!r}: the model was replaced or the folder mixes runs; evaluate the zip with --env instead"
        )
    options = dict(args.policy_option or [])
    if options:
        setter = getattr(model.policy, "set_acting_options", None)
        if setter is None:
            parser.error(f"--policy-option: {type(model.policy).__name__} is not a communication policy of this package")
        try:
            setter(**options)
        except ValueError as e:
            parser.error(f"--policy-option: {e}")
    t0 = time.perf_counter()

    def progress(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    results = evaluate_model(
        model,
        env_spec,
        attacks,
        args.n_episodes,
        args.seeds,
        env_kwargs,
        vec_normalize=run.vec_normalize,
        progress=progress,
        n_envs=args.n_envs,
        n_attackers=n_attackers,
    )
    payload = {
        "model": str(model_path),
        "env_id": env_id,
        "backend": args.backend,
        "method": method or (meta or {}).get("method"),
        "n_episodes": args.n_episodes,
        "seeds": list(args.seeds),
        "env_kwargs": env_kwargs,
        **({"policy_options": options} if options else {}),
        "results": results,
        "wall_s": time.perf_counter() - t0,
    }
    _json_write(out, payload)
    from sb3_trustcomm.config.attack_spec import attack_cli_form
    from sb3_trustcomm.evaluation import EvaluationResult, format_table

    print(format_table([EvaluationResult.from_dict({**r, "label": attack_cli_form(r["label"])}) for r in results]))
    print(f"results: {out}")
    return 0


# ------------------------------------------------------------------------------------------------------------- report
def _cmd_report(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from sb3_trustcomm.experiment.report import write_report

    _unique(parser, "report input", [str(Path(p).resolve()) for p in args.inputs])
    if not args.inputs and not args.storage:
        parser.error("report needs eval JSON files / run folders and/or --storage")
    if args.storage:
        from sb3_trustcomm.experiment.storage import parse_storage

        parse_storage(args.storage)
    inputs = [Path(p) for p in args.inputs]
    missing = [str(p) for p in inputs if not p.exists()]
    if missing:
        parser.error(f"report inputs not found: {', '.join(missing)}")
    _check_output_dir(parser, "--out", args.out)
    from sb3_trustcomm.experiment.report import check_eval_json

    for p in [*inputs, *(q / "eval.json" for q in inputs if q.is_dir())]:
        if p.suffix == ".json" and p.is_file():
            try:
                check_eval_json(p)
            except ValueError as exc:
                parser.error(str(exc))
    path = write_report(inputs, args.out, storage=args.storage, study_name=args.study_name)
    print(f"report: {path}")
    return 0


# ------------------------------------------------------------------------------------------------------------- render
def _cmd_render(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from sb3_trustcomm.experiment.render import render_episode

    _unique(parser, "--attackers", args.attackers)
    run = resolve_run(args.model, args.env)
    if run.error:
        parser.error(run.error)
    _check_output_dir(parser, "--out", args.out)
    model_path, env_id = run.model_path, run.env_id
    config = dict((run.env_kwargs or {}).get("config") or {})
    if args.attackers is not None:
        config = {**config, "attackers": args.attackers}
    model = load_model(model_path, learner=run.learner)
    from sb3_trustcomm.experiment.training import check_attacks_fit

    check_attacks_fit(model, [args.attack])  # before the episode is played or a frame written
    out = render_episode(
        model,
        env_id,
        args.out,
        attack=args.attack,
        seed=args.seed,
        env_config=config,
        max_steps=args.max_steps,
        gif=not args.png_only,
        fps=args.fps,
        normalize_obs=read_vec_normalize(run.vec_normalize).normalize_obs if run.vec_normalize else None,
        backend=args.backend,
    )
    print(f"render: {out}")
    return 0


# --------------------------------------------------------------------------------------------------------------- tune
def _cmd_tune(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from sb3_trustcomm.experiment import tuning
    from sb3_trustcomm.experiment.study import StudyConfig, load_study_config

    _check_output_dir(parser, "--out", args.out)
    study_path = args.study
    if study_path is not None and not Path(study_path).is_file():
        from sb3_trustcomm.config.loading import shipped_study_path

        study_path = shipped_study_path(study_path) or study_path  # a shipped study by name, from any folder
    study_cfg = load_study_config(study_path) if study_path else StudyConfig()
    overrides = {
        k: v
        for k, v in {
            "env_id": args.env,
            "method": args.method,
            "learner": args.algo,
            "config": args.config,
            "model": args.model,
            "mode": args.mode,
            "n_timesteps": args.n_timesteps,
            "study_name": args.study_name,
            "storage": args.storage,
            "seed": args.seed,
            "n_eval_episodes": args.n_eval_episodes,
            "n_evaluations": args.n_evaluations,
            "min_clean_success": args.min_clean_success,
        }.items()
        if v is not None
    }
    study_cfg = study_cfg.replace(**overrides)
    if study_cfg.storage is not None:  # before the study folder or any trial: one parser, one error naming the value
        from sb3_trustcomm.experiment.storage import parse_storage

        parse_storage(study_cfg.storage, *(("command line", "--storage") if args.storage else (str(study_path), "storage")))
    if args.attack is not None:
        study_cfg = study_cfg.replace(attack=args.attack.to_dict())
    study = tuning.run_study(
        study_cfg,
        n_trials=args.n_trials,
        worker_id=args.worker_id,
        out_dir=args.out,
        max_total_trials=args.max_total_trials,
        timeout=args.timeout,
    )
    tuning.print_summary(study)
    return 0


def _cmd_demo(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    if args.train:
        from sb3_trustcomm.experiment.demo_train import run_training_demo

        run_training_demo(out_dir=args.out, n_timesteps=args.n_timesteps, n_episodes=args.n_episodes, seed=args.seed,
                          env_id=args.env, progress_bar=args.progress_bar)  # fmt: skip
        return 0
    if args.n_timesteps is not None:
        parser.error("demo: -n/--n-timesteps only applies with --train (the default demo trains nothing)")
    from sb3_trustcomm.experiment.demo import run_demo

    run_demo(out_dir=args.out, checkpoints=args.checkpoints, env_id=args.env, n_episodes=args.n_episodes, seed=args.seed)
    return 0


# ------------------------------------------------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    """The ``trustcomm`` argument parser."""
    from sb3_trustcomm import __version__

    parser = argparse.ArgumentParser(
        prog="trustcomm",
        description="TrustCommNet on Stable-Baselines3: train, evaluate, tune",
        formatter_class=_HelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"sb3-trustcomm {__version__}")
    parser.add_argument(
        "--threads",
        type=_nonneg_int,
        default=1,
        help="torch threads (default 1: fastest for SB3 on small CPUs; 0 = torch default)",
    )
    sub = parser.add_subparsers(
        dest="command",
        required=True,
        metavar="{train,evaluate,tune,report,render,demo,campaign,checkpoints,reproduce}",
    )
    _add = sub.add_parser

    def add_parser(name: str, **kwargs: Any) -> argparse.ArgumentParser:  # every verb shows its defaults
        kwargs.setdefault("formatter_class", _HelpFormatter)
        return _add(name, **kwargs)

    sub.add_parser = add_parser  # type: ignore[method-assign]

    p = sub.add_parser("train", help="train a method on an env from a zoo config")
    p.add_argument("--env", type=_registered_env, help="gymnasium env id, e.g. TrustComm/Intersection-v1")
    p.add_argument("--method", choices=sorted(METHODS), help="communication method (default: the config's, else trustcomm)")
    p.add_argument("--algo", choices=LEARNERS, default="ppo", help="learner (default ppo)")
    p.add_argument("-c", "--config", help="zoo YAML (default zoo_configs/<method>_<algo>.yml)")
    p.add_argument("--seed", type=_nonneg_int, help="seed of the model and the training envs (default 0)")
    p.add_argument(
        "-n", "--n-timesteps", type=_positive_int, help="override the config's n_timesteps (with --resume: a new target)"
    )
    p.add_argument("--out", help="run folder (default runs/<env>_<method>_<algo>_s<seed>)")
    p.add_argument("--checkpoint-freq", type=_positive_int, help="timesteps between checkpoints (default total/10)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    p.add_argument("--force", action="store_true", help="delete the run already in --out and start afresh")
    p.add_argument(
        "--init-from", help="start from this model's weights (zip or run folder): the paper's re-training under attack"
    )
    p.add_argument(
        "--progress-bar", action=argparse.BooleanOptionalAction, default=sys.stdout.isatty(), help="rich progress bar"
    )
    p.add_argument("-v", "--verbose", type=int, default=0, choices=[0, 1, 2], help="SB3 verbosity")
    p.add_argument("--backend", choices=list(BACKENDS), help="simulator (default: the config's backend, else highway-env)")
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser("evaluate", help="evaluate a model clean and under attacks (JSON + table)")
    p.add_argument("model", help="model .zip, a `trustcomm train` run folder or an rl-zoo run folder")
    p.add_argument("--env", type=_registered_env, help="env id (default: from the run's run.json)")
    p.add_argument("-c", "--config", help="zoo YAML whose env_kwargs to use (default: the run's config.yml)")
    p.add_argument(
        "--attack",
        type=_attack_arg,
        action="append",
        help="name[:k=v,...] or name(k=v,...); repeatable (default: the run's attack); worst_case:epsilon=E plays a "
        "fixed ensemble on the same episodes and scores each episode by its worst member",
    )
    p.add_argument("--all-attacks", action="store_true", help=f"evaluate under {', '.join(DEFAULT_EVAL_ATTACKS)}")
    p.add_argument("--attackers", type=_nonneg_int, nargs="+", help="attacker agent indices (override the config)")
    p.add_argument("--n-attackers", type=_positive_int, help="draw this many attackers at random per episode instead of "
                   "the config's fixed indices (the protocol of the campaign's and the shipped evaluations)")  # fmt: skip
    p.add_argument("--n-episodes", type=_positive_int, default=100, help="episodes per seed")
    p.add_argument("--seeds", type=_nonneg_int, nargs="+", default=[0, 1, 2], help="one block of episodes per seed (distinct)")
    p.add_argument("--n-envs", type=_positive_int, default=1, help="envs stepped in lockstep per seed block: the same "
                   "episodes, policy and attack batched (default 1: one episode at a time)")  # fmt: skip
    p.add_argument("--out", help="JSON path (default <run>/eval.json; required for a shipped checkpoint folder, "
                   "one a manifest.json lists, whose files evaluate never overwrites)")  # fmt: skip
    p.add_argument("--policy-option", type=_policy_option, action="append", metavar="KEY=VALUE",
                   help="set an acting option of the loaded policy before evaluating (eta_trust, tom_radius, "
                   "sender_ablation: TrustCommRobust's sender ablation, off or fallback); repeatable; recorded "
                   "in the JSON")  # fmt: skip
    p.add_argument(
        "--backend",
        choices=list(BACKENDS),
        default="highway-env",
        help="simulator of the episodes; batched: one batched world started from highway-env's episode of each seed "
        "(the same episodes on both backends for the v1 ids; v0's traffic spawns draw from the batched generator)",
    )
    p.set_defaults(func=_cmd_evaluate)

    p = sub.add_parser("tune", help="Optuna study over trust thresholds and learning hyper-parameters")
    p.add_argument("--study", help="study config YAML, or the name of a shipped one (trustcomm_intersection, ...)")
    p.add_argument("--env", type=_registered_env, help="env id (default: the study config's)")
    p.add_argument("--method", choices=sorted(METHODS), help="method (default: the study config's)")
    p.add_argument("--algo", choices=LEARNERS, help="learner (default: the study config's)")
    p.add_argument("-c", "--config", help="zoo YAML of the trained entry (default: the shipped one of the method)")
    p.add_argument("-n", "--n-timesteps", type=_positive_int, help="training budget per trial")
    p.add_argument("--mode", choices=["defence", "attack"], help="defence: train per trial; attack: tune the attack")
    p.add_argument("--model", help="trained model attacked by an attack study")
    p.add_argument("--n-trials", type=_positive_int, default=10, help="trials run by this worker")
    p.add_argument("--max-total-trials", type=_positive_int, help="global budget over all workers")
    p.add_argument("--timeout", type=float, help="seconds for this worker")
    p.add_argument("--study-name", help="study name (default: the study config's)")
    p.add_argument("--storage", help="sqlite file/URL (default <out>/study.db), an RDB URL, or a .log journal file")
    p.add_argument("--worker-id", type=_nonneg_int, help="sampler seed = seed + worker id (default: the process id)")
    p.add_argument("--seed", type=_nonneg_int, help="base sampler seed (default: the study config's)")
    p.add_argument("--attack", type=_step_attack_arg, help="attack of the objective (default: the study config's)")
    p.add_argument("--n-eval-episodes", type=_positive_int, help="episodes per evaluation (default: the study config's)")
    p.add_argument("--n-evaluations", type=_positive_int, help="intermediate evaluations (pruning points) per trial")
    p.add_argument("--min-clean-success", type=float, help="guard: trials below this clean success are penalised")
    p.add_argument("--out", default="tuning_runs", help="folder for the study DB, trial logs, plots")
    p.set_defaults(func=_cmd_tune)

    p = sub.add_parser("report", help="markdown tables + plots from eval JSON, run folders, an Optuna study")
    p.add_argument("inputs", nargs="*", help="eval JSON files and/or run folders")
    p.add_argument("--out", default="report", help="folder for report.md and the plots")
    p.add_argument("--storage", help="Optuna storage to plot (history, importances)")
    p.add_argument("--study-name", help="study in --storage (default: the only one)")
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser("render", help="an episode as GIF/PNG frames with comm links and trust drawn")
    p.add_argument("model", help="model .zip or a run folder")
    p.add_argument("--env", type=_registered_env, help="env id (default: from the run's run.json)")
    p.add_argument("--attack", type=_step_attack_arg, help="name[:k=v,...] (default: no attack)")
    p.add_argument("--attackers", type=_nonneg_int, nargs="+", help="attacker agent indices (override the config)")
    p.add_argument("--seed", type=_nonneg_int, default=0, help="episode seed")
    p.add_argument("--max-steps", type=_positive_int, default=200, help="episode step limit")
    p.add_argument("--fps", type=_positive_int, default=5, help="GIF frames per second")
    p.add_argument("--png-only", action="store_true", help="write PNG frames only, no GIF")
    p.add_argument(
        "--backend", choices=list(BACKENDS), default="highway-env", help="simulator of the episode (batched: drawn on a copy)"
    )
    p.add_argument("--out", default="render", help="output folder")
    p.set_defaults(func=_cmd_render)

    p = sub.add_parser(
        "demo", help="shipped TrustComm vs MAGIC checkpoints: clean, PGD, adaptive PGD; table, GIF, plots (--train: short run)"
    )
    p.add_argument("--out", default="demo_output", help="output folder (overwritten)")
    p.add_argument("--checkpoints", default=None, help="checkpoint folder with manifest.json (default ./checkpoints, "
                   "else the demo's two checkpoints installed with the package)")  # fmt: skip
    p.add_argument("--train", action="store_true", help="train a short TrustComm run instead (PGD on at step 4000)")
    p.add_argument("--env", type=_registered_env, default=None, help="env id (default: TrustComm/Intersection-v1)")
    p.add_argument("-n", "--n-timesteps", type=_positive_int, default=None, help="training steps (--train only)")
    p.add_argument("--n-episodes", type=_positive_int, default=None, help="evaluation episodes per condition (default 10)")
    p.add_argument("--seed", type=_nonneg_int, default=0, help="seed")
    p.add_argument(
        "--progress-bar", action=argparse.BooleanOptionalAction, default=sys.stdout.isatty(), help="rich progress bar"
    )
    p.set_defaults(func=_cmd_demo)

    from sb3_trustcomm.experiment.campaign.cli import add_subcommands  # campaign, checkpoints, reproduce

    add_subcommands(sub, _positive_int, _nonneg_int)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``trustcomm`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    set_threads(args.threads)
    try:
        return int(args.func(args, parser) or 0)
    except ConfigError as e:
        parser.error(f"config error: {e}")
    except (FileNotFoundError, CheckpointError, RunFolderError) as e:
        parser.error(str(e))
    return 0


if __name__ == "__main__":
    sys.exit(main())
