"""Training, checkpointing and model loading behind ``trustcomm train`` / ``evaluate``, usable from Python.

``train(cfg, out_dir, ...)`` writes a run folder: ``run.json`` (what was asked), ``config.yml`` (the zoo entry used,
keyed by env id so rl-zoo can read it), ``progress.csv`` + TensorBoard events, ``monitor/`` (episode CSVs),
``checkpoints/ckpt_<steps>_steps.zip`` with ``checkpoints/latest.json`` (written atomically, temp file +
``os.replace``) and the final ``model.zip``. Checkpoints are taken at rollout boundaries, so ``resume=True`` continues
from exactly that state and reaches the same total number of timesteps. :mod:`sb3_trustcomm.experiment.cli`, the demo and the
Optuna objective all call into this module (the library never imports the command line).
"""

from __future__ import annotations

import contextlib
import copy
import json
import os
import time
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from sb3_trustcomm.config import LEARNERS, AttackSpec, ConfigError, RunConfig
from sb3_trustcomm.experiment.provenance import git_commit

__all__ = [
    "AtomicCheckpointCallback",
    "CheckpointError",
    "check_attacks_fit",
    "check_trainable",
    "detect_learner",
    "evaluate_model",
    "load_model",
    "load_vec_normalize",
    "read_json_file",
    "read_latest_checkpoint",
    "train",
]


def _json_write(path: Path, obj: Any) -> None:
    from sb3_trustcomm.io import atomic_write_json

    atomic_write_json(path, obj)


def _yaml_write(path: Path, obj: Any) -> None:
    import yaml

    from sb3_trustcomm.io import atomic_write_text, to_jsonable

    atomic_write_text(path, yaml.safe_dump(to_jsonable(obj), sort_keys=False))


class CheckpointError(ValueError):
    """A model / checkpoint file is missing pieces, corrupt, or of another algorithm."""


def read_json_file(path: str | os.PathLike, what: str, required: Sequence[str] = ()) -> dict[str, Any]:
    """A JSON object from ``path``; :class:`CheckpointError` naming the file when it is unreadable, truncated, not an
    object or lacks one of ``required`` (``what`` says what the file is, e.g. ``"run metadata"``)."""
    try:
        data = json.loads(Path(path).read_text())
    except OSError as exc:
        raise CheckpointError(f"{what} {str(path)!r} cannot be read: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise CheckpointError(f"{what} {str(path)!r} is corrupt or truncated (not valid JSON: {exc})") from None
    if not isinstance(data, dict):
        raise CheckpointError(f"{what} {str(path)!r} is corrupt: expected a JSON object, got {type(data).__name__}")
    missing = [k for k in required if k not in data]
    if missing:
        raise CheckpointError(f"{what} {str(path)!r} is corrupt: missing key(s) {missing}")
    return data


def detect_learner(path: str | os.PathLike) -> str:
    """``ppo`` or ``a2c`` for a saved model: from ``run.json`` next to it, else from the zip's saved attributes."""
    run_json = Path(path).resolve().parent / "run.json"
    if run_json.is_file():
        learner = read_json_file(run_json, "run metadata").get("learner")
        if learner in LEARNERS:
            return learner
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
    except (zipfile.BadZipFile, KeyError, ValueError) as exc:
        raise CheckpointError(f"{str(path)!r} is not a saved sb3-trustcomm model ({type(exc).__name__}: {exc})") from None
    return "ppo" if "clip_range" in data or "n_epochs" in data else "a2c"


def load_model(path: str | os.PathLike, env: Any = None, learner: str | None = None, **kwargs: Any):
    """Load a TrustCommPPO / TrustCommA2C zip (learner detected when not given). The attack is never reloaded."""
    from sb3_trustcomm.config import algo_class

    if not os.path.isfile(path):
        raise FileNotFoundError(f"no model file {str(path)!r}")
    cls = algo_class(learner or detect_learner(path))
    try:
        return cls.load(path, env=env, **kwargs)
    except (KeyboardInterrupt, MemoryError):
        raise
    except Exception as exc:  # a corrupt member (data, policy.pth, ...) surfaces as almost any exception type
        raise CheckpointError(f"cannot load {str(path)!r} with {cls.__name__}: {type(exc).__name__}: {exc}") from None


# ------------------------------------------------------------------------------------------------------ checkpointing
class AtomicCheckpointCallback(BaseCallback):
    """Save the model every ``save_freq`` timesteps, atomically, at a rollout boundary.

    The save happens in ``on_rollout_start``, i.e. after the previous policy update and before any new env step, so a
    checkpoint is a consistent state: parameters, optimiser, ``num_timesteps`` and schedules agree. Files:
    ``<dir>/ckpt_<num_timesteps>_steps.zip`` and ``<dir>/latest.json`` (``{"num_timesteps", "path", "time"}``),
    each written to a temporary file and ``os.replace``-d into place, the pointer after the zip. ``keep_last``
    older zips are kept (0 = keep all).
    """

    def __init__(
        self,
        save_freq: int,
        save_dir: str | os.PathLike,
        keep_last: int = 2,
        verbose: int = 0,
        monitor_dir: str | os.PathLike | None = None,
    ):
        super().__init__(verbose)
        self.monitor_dir = Path(monitor_dir) if monitor_dir is not None else None
        if save_freq < 1:
            raise ValueError(f"save_freq must be >= 1, got {save_freq}")
        self.save_freq = int(save_freq)
        self.save_dir = Path(save_dir)
        self.keep_last = int(keep_last)
        self._last_saved: int | None = None

    def _on_training_start(self) -> None:
        latest = read_latest_checkpoint(self.save_dir)
        self._last_saved = latest["num_timesteps"] if latest else None

    def _on_rollout_start(self) -> None:
        n = self.model.num_timesteps
        last = self._last_saved if self._last_saved is not None else 0
        if n > 0 and n - last >= self.save_freq and n != self._last_saved:
            self.save_now()

    def _on_step(self) -> bool:
        return True

    def save_now(self) -> Path:
        """Write a checkpoint for the model's current ``num_timesteps`` and update ``latest.json``."""
        from sb3_trustcomm.experiment.run_folder import log_positions
        from sb3_trustcomm.io import atomic_save_model

        n = int(self.model.num_timesteps)
        path = self.save_dir / f"ckpt_{n}_steps.zip"
        atomic_save_model(self.model, path)
        pointer: dict[str, Any] = {"num_timesteps": n, "path": path.name, "time": time.time()}
        vec_normalize = self.model.get_vec_normalize_env()
        if vec_normalize is not None:
            _save_vec_normalize(vec_normalize, self.save_dir / f"ckpt_{n}_steps.vecnormalize.pkl")
            pointer["vecnormalize"] = f"ckpt_{n}_steps.vecnormalize.pkl"
        if self.monitor_dir is not None:  # episode rows at this state: a resume cuts the monitors back to them
            pointer["logs"] = {"monitor": log_positions(self.monitor_dir)}
        _json_write(self.save_dir / "latest.json", pointer)
        self._last_saved = n
        if self.verbose:
            print(f"checkpoint: {path} (num_timesteps={n})")
        if self.keep_last > 0:
            ckpts = sorted(self.save_dir.glob("ckpt_*_steps.zip"), key=lambda p: int(p.stem.split("_")[1]))
            for old in ckpts[: -self.keep_last]:
                old.unlink(missing_ok=True)
                old.with_suffix(".vecnormalize.pkl").unlink(missing_ok=True)
        return path


def read_latest_checkpoint(save_dir: str | os.PathLike) -> dict[str, Any] | None:
    """The ``latest.json`` pointer of a checkpoint folder (None if absent or pointing at a missing file)."""
    pointer = Path(save_dir) / "latest.json"
    if not pointer.is_file():
        return None
    info = read_json_file(pointer, "checkpoint pointer", required=("num_timesteps", "path"))
    if not isinstance(info["num_timesteps"], int) or not isinstance(info["path"], str):
        raise CheckpointError(f"checkpoint pointer {str(pointer)!r} is corrupt: {info!r}")
    if not (Path(save_dir) / info["path"]).is_file():
        return None
    return info


def _save_vec_normalize(vec_normalize: Any, path: Path) -> None:
    """VecNormalize statistics, written atomically (temp file + ``os.replace``)."""
    import pickle

    from sb3_trustcomm.io import atomic_write_bytes

    venv, vec_normalize.venv = vec_normalize.venv, None  # VecNormalize.save does the same: the env is not pickled
    try:
        data = pickle.dumps(vec_normalize)
    finally:
        vec_normalize.venv = venv
    atomic_write_bytes(path, data)


def load_vec_normalize(path: str | os.PathLike, venv: Any) -> Any:
    """``VecNormalize.load`` with a :class:`CheckpointError` naming a corrupt file; evaluation mode off."""
    from stable_baselines3.common.vec_env import VecNormalize

    try:
        return VecNormalize.load(str(path), venv)
    except (KeyboardInterrupt, MemoryError):
        raise
    except Exception as exc:
        raise CheckpointError(f"cannot load VecNormalize statistics {str(path)!r}: {type(exc).__name__}: {exc}") from None


# -------------------------------------------------------------------------------------------------------------- train
def check_trainable(cfg: RunConfig, init_from: str | os.PathLike | None = None) -> Any:
    """Build what :func:`train` builds (the entry's envs, reset once; the model; its callbacks; the ``init_from``
    weights loaded into it), writing nothing; returns the untrained model (its env closed), e.g. to check that an
    attack fits its policy (:func:`check_attacks_fit`).

    The file checks (:func:`~sb3_trustcomm.config.validate_entry`) see keys and values; some errors only show when the
    env or the policy is built: an env config key or value the scenario refuses, AME's ``ablate_k`` >= ``n_agents``,
    a key the batched backend does not take, weights of another architecture. They come back here as one
    :class:`ConfigError` naming the config file and the env id.
    """
    import warnings

    where = f"{cfg.source}: {cfg.env_id}"
    env = None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # SB3's mini-batch size notes belong to the real run, not to this probe
            env = cfg.make_env(seed=0)
            env.reset()
            model = cfg.build_model(env, seed=0)
            cfg.build_callbacks()
    except (KeyboardInterrupt, MemoryError):
        raise
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    except Exception as exc:  # a ValueError / TypeError / AssertionError of the env, the policy or SB3
        raise ConfigError(f"{where}: cannot build the env or the model: {type(exc).__name__}: {exc}") from None
    finally:
        if env is not None:
            env.close()
    if init_from is not None:
        _load_init_weights(model, cfg, init_from)
    return model


def _load_init_weights(model: Any, cfg: RunConfig, init_from: str | os.PathLike) -> None:
    try:
        model.set_parameters(str(init_from), exact_match=True, device=model.device)
    except (ValueError, RuntimeError, KeyError) as exc:
        raise ConfigError(
            f"--init-from {str(init_from)!r}: its weights do not fit this config's policy "
            f"({cfg.policy}, policy_kwargs={cfg.policy_kwargs}): {exc}"
        ) from None


def train(
    cfg: RunConfig,
    out_dir: str | os.PathLike,
    seed: int = 0,
    total_timesteps: int | None = None,
    checkpoint_freq: int | None = None,
    progress_bar: bool = False,
    resume: bool = False,
    verbose: int = 0,
    extra_callbacks: Sequence[Any] = (),
    init_from: str | os.PathLike | None = None,
    force: bool = False,
    log_every_s: float | None = None,
):
    """Train ``cfg`` into ``out_dir`` (see the module docstring for the layout); returns the model.

    Before the folder is touched, :func:`check_trainable` builds the env, the model and the callbacks once, so a
    config that only fails when they are built is refused with nothing written (a failed start never blocks the next
    ``train`` into the same folder; a run that fails before its first checkpoint is removed, as there is nothing to
    resume from). The folder is locked for the whole run (a second process on it gets
    :class:`RunFolderError`), and a folder that already holds a run is refused unless ``resume`` (continue it) or
    ``force`` (delete its run files first).

    With ``init_from`` (a model zip of the same method and architecture) the new run starts from those weights and
    optimizer state with its own step counter: the paper's adversarial re-training phase (Sec. V.B), where a pretrained
    model trains on and the attack switches on at timestep 4000 of the new run.

    With ``resume=True`` the last checkpoint in ``out_dir/checkpoints`` is loaded and training continues to the same
    total (``learn(total - num_timesteps, reset_num_timesteps=False)``).

    ``log_every_s`` (without ``progress_bar``): print plain progress lines (steps, steps/s, ETA) to stdout at most
    that many seconds apart and at each tenth of the steps, for logs that are not a terminal
    (:class:`~sb3_trustcomm.experiment.progress.TrainProgressCallback`).
    """
    from sb3_trustcomm.experiment.run_folder import prepare_run_folder, remove_run_files, run_folder_lock

    if log_every_s is not None and not progress_bar:
        from sb3_trustcomm.experiment.progress import TrainProgressCallback

        extra_callbacks = [*extra_callbacks, TrainProgressCallback(log_every_s)]
    if not resume:  # a resumed run was checked when it started; its folder already exists
        check_trainable(cfg, init_from)
    existed, lock_existed = Path(out_dir).exists(), (Path(out_dir) / ".lock").exists()
    failed_start = False
    try:
        with run_folder_lock(out_dir) as run_dir:
            prepare_run_folder(run_dir, resume=resume, force=force)
            try:
                return _train_locked(
                    cfg, run_dir, seed, total_timesteps, checkpoint_freq, progress_bar, resume, verbose, extra_callbacks,
                    init_from,
                )  # fmt: skip
            except BaseException:
                if not resume and not (run_dir / "checkpoints" / "latest.json").is_file():
                    remove_run_files(run_dir)  # nothing to resume from: leave no run behind to block the next start
                    failed_start = True
                raise
    finally:
        if failed_start:  # the lock is released: its file goes if this call made it, and so does a folder made for it
            if not lock_existed:
                (Path(out_dir) / ".lock").unlink(missing_ok=True)
            if not existed:
                with contextlib.suppress(OSError):
                    Path(out_dir).rmdir()


def _train_locked(
    cfg: RunConfig,
    run_dir: Path,
    seed: int,
    total_timesteps: int | None,
    checkpoint_freq: int | None,
    progress_bar: bool,
    resume: bool,
    verbose: int,
    extra_callbacks: Sequence[Any],
    init_from: str | os.PathLike | None,
):
    from sb3_trustcomm.experiment.run_folder import cut_logs_to_checkpoint, make_logger, restore_monitor_clocks

    ckpt_dir = run_dir / "checkpoints"
    total = int(total_timesteps or cfg.n_timesteps)
    if checkpoint_freq is None:
        checkpoint_freq = max(1, total // 10)
    latest = read_latest_checkpoint(ckpt_dir) if resume else None
    if resume and latest is None:
        raise FileNotFoundError(f"--resume: no checkpoint in {ckpt_dir}")
    start = int(latest["num_timesteps"]) if latest else 0
    cut = cut_logs_to_checkpoint(run_dir, latest, cfg.n_envs) if latest else {"clocks": {}, "time_offset": 0.0}
    if not resume:
        _json_write(
            run_dir / "run.json",
            {
                "env_id": cfg.env_id,
                "method": cfg.method,
                "learner": cfg.learner,
                "config": cfg.source,
                "seed": seed,
                "n_timesteps": total,
                "checkpoint_freq": checkpoint_freq,
                "attack_start": cfg.attack_start,
                "attack": cfg.attack.to_dict() if cfg.attack else None,
                "init_from": str(init_from) if init_from else None,
                "backend": cfg.backend,
                "git_commit": git_commit(),  # provenance: the checkout that trained it (None outside git)
            },
        )
        _yaml_write(run_dir / "config.yml", {cfg.env_id: {**cfg.to_entry(), "n_timesteps": float(total)}})
    elif start < total and (run_dir / "run.json").is_file():
        # provenance of a resumed run: run.json's git_commit is the checkout that started it; each resume adds the
        # checkout (and step) it continued from, so a model trained across a code change says so
        meta = json.loads((run_dir / "run.json").read_text())
        meta["resumed"] = [*meta.get("resumed", []), {"from_timesteps": start, "git_commit": git_commit()}]
        _json_write(run_dir / "run.json", meta)

    monitor_kwargs = {} if not resume else {"override_existing": False}
    cfg = copy.deepcopy(cfg)
    cfg.monitor_kwargs = {**cfg.monitor_kwargs, **monitor_kwargs}
    # new env seeds after a resume, so the continued run does not replay the first episodes
    env = cfg.make_env(seed=seed + start, monitor_dir=str(run_dir / "monitor"))
    restore_monitor_clocks(env, cut["clocks"])
    if latest and latest.get("vecnormalize") and cfg.normalize is not None:
        from stable_baselines3.common.vec_env import VecNormalize

        inner = env.venv if isinstance(env, VecNormalize) else env
        env = load_vec_normalize(ckpt_dir / latest["vecnormalize"], inner)
    if latest:
        model = load_model(ckpt_dir / latest["path"], env=env, learner=cfg.learner)
        model.set_random_seed(seed + start)
    else:
        model = cfg.build_model(env, seed=seed, verbose=verbose)
        if init_from is not None:
            _load_init_weights(model, cfg, init_from)
    model.set_logger(make_logger(run_dir, verbose, purge_step=start + 1 if latest else None, time_offset=cut["time_offset"]))
    ckpt = AtomicCheckpointCallback(checkpoint_freq, ckpt_dir, verbose=verbose, monitor_dir=run_dir / "monitor")
    callbacks = [*cfg.build_callbacks(), ckpt, *extra_callbacks]
    remaining = total - model.num_timesteps
    if remaining > 0:
        model.learn(
            remaining,
            callback=callbacks,
            reset_num_timesteps=not latest,
            progress_bar=progress_bar,
            tb_log_name=cfg.method,
        )
    else:  # resumed at (or past) the target: nothing to learn, the checkpoint callback was never started
        ckpt.init_callback(model)
    ckpt.save_now()
    from sb3_trustcomm.io import atomic_save_model

    vec_normalize = model.get_vec_normalize_env()
    if vec_normalize is not None:
        _save_vec_normalize(vec_normalize, run_dir / "vecnormalize.pkl")
    atomic_save_model(model, run_dir / "model.zip")
    env.close()
    return model


# ----------------------------------------------------------------------------------------------------------- evaluate
def evaluate_model(
    model: Any,
    env_id: str | Callable[..., Any],
    attacks: Sequence[AttackSpec | None],
    n_episodes: int = 100,
    seeds: Sequence[int] = (0,),
    env_kwargs: dict[str, Any] | None = None,
    vec_normalize: Any = None,
    progress: Callable[[str], None] | None = None,
    n_envs: int = 1,
    n_attackers: int = 1,
) -> list[dict[str, Any]]:
    """Run the evaluation harness clean (None) and under each attack (same seeds, so the same episodes).

    ``env_id``: a registered id or an env constructor taking ``config=`` (e.g. the batched backend's
    :func:`~sb3_trustcomm.batched.make_single_world_env` behind ``trustcomm evaluate --backend batched``).

    ``vec_normalize``: the run's VecNormalize statistics (an object or a ``vecnormalize.pkl`` path), applied to the
    observations of a model trained with ``normalize``. ``progress``: called with one line per finished seed block
    (condition, seed, success so far). ``n_envs``: envs in lockstep per seed block (``evaluate(..., n_envs=...)``).
    ``n_attackers``: attackers drawn per episode when ``env_kwargs`` fixes no ``attackers`` indices.
    Returns one ``EvaluationResult.to_dict()`` per condition, with ``attack_label``.

    :raises ConfigError: before any episode is played, for an attack the model's policy cannot take (e.g.
        ``adaptive_pgd``, ``selective`` or ``mimic`` on a policy without TrustNet), naming the attack.
    """
    if isinstance(vec_normalize, (str, os.PathLike)):
        vec_normalize = read_vec_normalize(vec_normalize)
    normalize_obs = vec_normalize.normalize_obs if vec_normalize is not None else None
    from sb3_trustcomm.evaluation import evaluate

    seeds = [int(s) for s in seeds]
    duplicates = sorted({s for i, s in enumerate(seeds) if s in seeds[:i]})
    if duplicates:
        raise ValueError(f"seeds={seeds} repeats {duplicates}: a repeated seed replays the same episodes")
    check_attacks_fit(model, attacks, progress)
    from sb3_trustcomm.experiment.progress import Rate

    results = []
    overall = Rate(len(attacks) * len(seeds) * int(n_episodes))  # episodes of every condition: the ETA of the command
    for k, spec in enumerate(attacks):
        label = spec.label() if spec is not None else "clean"
        t0 = time.perf_counter()

        def on_block(blocks: list[dict[str, Any]], k: int = k, label: str = label, t0: float = t0) -> None:
            done = [b["success_rate"] for b in blocks]
            last = blocks[-1]
            member = f" member {last['member_index'] + 1}/{last['n_members']} {last['member']}" if "member" in last else ""
            progress(  # type: ignore[misc]
                f"[evaluate] {k + 1}/{len(attacks)} {label}{member}: seed {last['seed']} done ({len(blocks)}/{len(seeds)}"
                f" blocks of {n_episodes} episodes), success {done[-1]:.2f}, mean so far {sum(done) / len(done):.2f}"
                f" ({time.perf_counter() - t0:.0f}s); all: "
                + overall.describe((k * len(seeds) + len(blocks)) * int(n_episodes), "episodes")
            )

        result = evaluate(
            model,
            env_id,
            attack=spec.to_dict() if spec is not None else None,
            n_episodes=n_episodes,
            seeds=seeds,
            env_kwargs=env_kwargs,
            label=label,
            normalize_obs=normalize_obs,
            on_block=on_block if progress is not None else None,
            n_envs=n_envs,
            n_attackers=n_attackers,
        )
        results.append({**result.to_dict(), "attack_label": label})
    return results


def check_attacks_fit(model: Any, attacks: Sequence[AttackSpec | None], progress: Callable[[str], None] | None = None) -> None:
    """Before any episode: every attack of ``attacks`` must fit ``model``'s policy (checked by attaching each one); an
    ensemble names the members it will skip (through ``progress``) and fails only if it can run none.

    :raises ConfigError: naming the attack and what the policy lacks.
    """
    from sb3_trustcomm.comm.view import MissingModuleError
    from sb3_trustcomm.evaluation.ensemble import is_ensemble, runnable_members
    from sb3_trustcomm.evaluation.policy_access import check_attack_fits

    policy = getattr(model, "policy", model)
    for spec in attacks:
        if spec is None:
            continue
        attack = spec.build()
        try:
            if is_ensemble(attack):
                _, skipped = runnable_members(policy, attack)
                for member, reason in skipped.items():
                    if progress is not None:
                        progress(f"[evaluate] {spec.label()}: skipping member {member}: {reason}")
            else:
                check_attack_fits(policy, attack)
        except (MissingModuleError, TypeError, ValueError) as exc:
            raise ConfigError(f"--attack {spec.cli()}: cannot be evaluated on this model: {exc}") from None


def read_vec_normalize(path: str | os.PathLike) -> Any:
    """The VecNormalize statistics of a run (``vecnormalize.pkl``), without an env (only ``normalize_obs`` is used)."""
    import pickle

    try:
        with open(path, "rb") as f:
            obj = pickle.load(f)
    except (KeyboardInterrupt, MemoryError):
        raise
    except Exception as exc:
        raise CheckpointError(f"VecNormalize statistics {str(path)!r} are corrupt: {type(exc).__name__}: {exc}") from None
    if not callable(getattr(obj, "normalize_obs", None)):
        raise CheckpointError(f"{str(path)!r} holds a {type(obj).__name__}, not VecNormalize statistics")
    obj.training = False
    return obj
