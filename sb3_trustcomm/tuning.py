"""Optuna studies over the trust thresholds and learning hyper-parameters (``trustcomm tune``).

Two kinds of study, chosen by ``mode`` in the study config (``tuning/*.yml``):

``defence`` (default)
    Each trial trains the configured method (zoo entry + sampled values, e.g. ``policy_kwargs.eta_trust``,
    ``learning_rate``, ``tom_coef``) for ``n_timesteps`` with the entry's attack callback (attack from step 4000), and
    every ``n_timesteps / n_evaluations`` steps evaluates the success rate *under attack*, reporting it at
    ``step = num_timesteps`` so the :class:`optuna.pruners.MedianPruner` can stop bad trials early. The objective is the
    final success under attack, guarded by clean success: a trial whose clean success is below
    ``min_clean_success`` scores ``attacked - 1`` (below every trial that passes the guard, but still ordered), so
    "robust because it never does anything" is not rewarded.
``attack``
    The attacker's side: for a fixed trained ``model``, sample the attack's thresholds (``attack.beta``,
    ``attack.alpha``, ``attack.steps``...) and *minimise* the victims' success: the strongest attack under the budget
    ``epsilon``. No training, so it is cheap; one evaluation per eval seed is reported for pruning.

The attacker's ``beta`` is tuned by the ``attack`` study; a ``defence`` study evaluates against the attack it is
configured with (tuning ``attack.*`` in a defence study would let the defender pick the attack it likes best).

Storage (``--storage``): default an SQLite file ``<out>/study.db`` (embedded, nothing to start); a path ending in
``.log`` is a :class:`~optuna.storages.JournalStorage` file (several processes on one machine, NFS friendly); any
``dialect://`` URL is an RDB (PostgreSQL/MySQL for many machines) with heartbeats and retry of crashed trials. Studies
are created with ``load_if_exists=True`` so workers join and runs resume; ``optuna-dashboard <storage>`` reads them.
Each worker's TPE sampler gets ``seed + worker_id`` (worker id defaults to the process id), never one shared seed.
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
import math
import os
import subprocess
import sys
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from sb3_trustcomm.config import ConfigError, RunConfig, default_config_path, load_zoo_file, parse_attack_spec, validate_entry

__all__ = [
    "DEFAULT_SEARCH_SPACE",
    "StudyConfig",
    "TrialEvalCallback",
    "apply_params",
    "create_study",
    "load_study_config",
    "make_storage",
    "print_summary",
    "run_study",
    "sample_params",
]

DEFAULT_SEARCH_SPACE: dict[str, dict[str, Any]] = {
    "policy_kwargs.eta_trust": {"type": "float", "low": 0.05, "high": 0.95},
    "learning_rate": {"type": "float", "low": 1e-4, "high": 3e-3, "log": True},
    "ent_coef": {"type": "float", "low": 1e-4, "high": 0.05, "log": True},
    "tom_coef": {"type": "float", "low": 0.01, "high": 1.0, "log": True},
    "trust_coef": {"type": "float", "low": 0.01, "high": 1.0, "log": True},
}
ATTACK_SEARCH_SPACE: dict[str, dict[str, Any]] = {
    "attack.beta": {"type": "float", "low": 0.0, "high": 0.9},
    "attack.alpha": {"type": "float", "low": 0.01, "high": 0.5, "log": True},
    "attack.steps": {"type": "int", "low": 1, "high": 20},
}
_SPACE_KEYS = {"type", "low", "high", "log", "step", "choices"}


@dataclass(frozen=True)
class StudyConfig:
    """Everything a study needs; loaded from ``tuning/*.yml`` (unknown keys -> :class:`ConfigError`)."""

    study_name: str = "trustcomm-commrelay"
    mode: str = "defence"
    env_id: str = "TrustComm/CommRelay-v0"
    method: str = "trustcomm"
    learner: str = "ppo"
    config: str | None = None
    model: str | None = None
    n_timesteps: int | None = None
    storage: str | None = None
    seed: int = 0
    attack: dict[str, Any] | None = None
    n_eval_episodes: int = 10
    n_evaluations: int = 3
    eval_seeds: tuple[int, ...] = (10_000,)
    min_clean_success: float = 0.0
    sampler: dict[str, Any] = field(default_factory=lambda: {"name": "tpe", "n_startup_trials": 5})
    pruner: dict[str, Any] = field(default_factory=lambda: {"name": "median", "n_startup_trials": 3})
    search_space: dict[str, dict[str, Any]] | None = None
    source: str = "<defaults>"

    def replace(self, **changes: Any) -> StudyConfig:
        """A copy with ``changes`` applied and re-validated."""
        out = dataclasses.replace(self, **changes)
        out.validate()
        return out

    @property
    def direction(self) -> str:
        return "minimize" if self.mode == "attack" else "maximize"

    @property
    def space(self) -> dict[str, dict[str, Any]]:
        if self.search_space is not None:
            return self.search_space
        return ATTACK_SEARCH_SPACE if self.mode == "attack" else DEFAULT_SEARCH_SPACE

    def zoo_path(self) -> Path:
        return Path(self.config) if self.config else default_config_path(self.method, self.learner)

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the file, key and value of the first problem."""
        src = self.source
        if self.mode not in ("defence", "attack"):
            raise ConfigError(src, "mode", self.mode, "expected 'defence' or 'attack'")
        if self.mode == "attack" and not self.model:
            raise ConfigError(src, "model", self.model, "an attack study needs the trained model to attack")
        if self.n_timesteps is not None and (not isinstance(self.n_timesteps, int) or self.n_timesteps < 1):
            raise ConfigError(src, "n_timesteps", self.n_timesteps, "expected an integer >= 1")
        for key in ("n_eval_episodes", "n_evaluations"):
            v = getattr(self, key)
            if not isinstance(v, int) or v < 1:
                raise ConfigError(src, key, v, "expected an integer >= 1")
        if not 0.0 <= float(self.min_clean_success) <= 1.0:
            raise ConfigError(src, "min_clean_success", self.min_clean_success, "expected a success rate in [0, 1]")
        if self.attack is not None:
            parse_attack_spec(self.attack, src, "attack")
        if self.sampler.get("name", "tpe") not in ("tpe", "random"):
            raise ConfigError(src, "sampler.name", self.sampler.get("name"), "expected 'tpe' or 'random'")
        if self.pruner.get("name", "median") not in ("median", "none"):
            raise ConfigError(src, "pruner.name", self.pruner.get("name"), "expected 'median' or 'none'")
        for key, spec in self.space.items():
            _validate_space(src, key, spec, self.mode)


def _validate_space(src: str, key: str, spec: Any, mode: str) -> None:
    where = f"search_space.{key}"
    if not isinstance(spec, Mapping) or not set(spec) <= _SPACE_KEYS:
        raise ConfigError(src, where, spec, f"expected a mapping with keys from {sorted(_SPACE_KEYS)}")
    kind = spec.get("type")
    if kind in ("float", "int"):
        low, high = spec.get("low"), spec.get("high")
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (low, high)) or low > high:
            raise ConfigError(src, where, spec, "needs numeric low <= high")
        if spec.get("log") and low <= 0:
            raise ConfigError(src, f"{where}.low", low, "log scale needs low > 0")
        if key.endswith("eta_trust") and not (0.0 <= low and high <= 1.0):
            raise ConfigError(src, where, spec, "eta_trust lives in [0, 1]")
    elif kind == "categorical":
        if not isinstance(spec.get("choices"), list) or not spec["choices"]:
            raise ConfigError(src, f"{where}.choices", spec.get("choices"), "needs a non-empty list")
    else:
        raise ConfigError(src, f"{where}.type", kind, "expected 'float', 'int' or 'categorical'")
    if mode == "attack" and not key.startswith("attack."):
        raise ConfigError(src, where, spec, "an attack study only tunes attack.* parameters")


def load_study_config(path: str | os.PathLike) -> StudyConfig:
    """Read and validate a study config YAML."""
    source = str(path)
    if not os.path.isfile(source):
        raise ConfigError(source, "<file>", source, "no such study config")
    with open(source) as f:
        data = yaml.safe_load(f) or {}
    if not isinstance(data, Mapping):
        raise ConfigError(source, "<top level>", data, "expected a mapping")
    names = {f.name for f in dataclasses.fields(StudyConfig)} - {"source"}
    for k, v in data.items():
        if k not in names:
            import difflib

            close = difflib.get_close_matches(str(k), sorted(names), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(source, str(k), v, f"unknown study key{hint}")
    data = dict(data)
    if "eval_seeds" in data:
        data["eval_seeds"] = tuple(data["eval_seeds"])
    if isinstance(data.get("n_timesteps"), float) and data["n_timesteps"].is_integer():
        data["n_timesteps"] = int(data["n_timesteps"])
    cfg = StudyConfig(**data, source=source)
    cfg.validate()
    return cfg


# ------------------------------------------------------------------------------------------------------------ storage
def make_storage(storage: str | None, default_dir: str | os.PathLike = ".") -> Any:
    """Optuna storage from a CLI string (see the module docstring); None -> ``<default_dir>/study.db``."""
    import optuna
    from optuna.storages import JournalStorage, RDBStorage

    try:  # optuna >= 4.9 (the older name is deprecated there)
        from optuna.storages import RetryHeartbeatStaleTrialCallback as Retry
    except ImportError:  # pragma: no cover - optuna < 4.9
        from optuna.storages import RetryFailedTrialCallback as Retry
    from optuna.storages.journal import JournalFileBackend

    if storage is None:
        Path(default_dir).mkdir(parents=True, exist_ok=True)
        storage = str(Path(default_dir) / "study.db")
    if storage.endswith(".log"):
        Path(storage).parent.mkdir(parents=True, exist_ok=True)
        return JournalStorage(JournalFileBackend(storage))
    if "://" not in storage:
        if not storage.endswith((".db", ".sqlite", ".sqlite3")):
            raise ValueError(f"storage {storage!r}: expected a .db/.sqlite file, a .log journal file or an RDB URL")
        Path(storage).parent.mkdir(parents=True, exist_ok=True)
        storage = f"sqlite:///{Path(storage).resolve()}"
    kwargs: dict[str, Any] = {"engine_kwargs": {"connect_args": {"timeout": 60}}} if storage.startswith("sqlite") else {}
    params = inspect.signature(RDBStorage.__init__).parameters
    retry_kw = "heartbeat_stale_trial_callback" if "heartbeat_stale_trial_callback" in params else "failed_trial_callback"
    for attempt in range(5):  # two workers creating the schema of a fresh SQLite file at once may collide
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                return RDBStorage(
                    storage,
                    heartbeat_interval=60,
                    grace_period=180,
                    **{retry_kw: Retry(max_retry=1)},
                    **kwargs,
                )
        except Exception:  # sqlalchemy OperationalError / IntegrityError during concurrent schema creation
            if attempt == 4:
                raise
            time.sleep(0.5 + attempt)
    raise AssertionError("unreachable")  # pragma: no cover


def make_sampler(cfg: StudyConfig, worker_id: int | None) -> Any:
    """TPE (v5 defaults: multivariate, constant liar) or random, seeded ``seed + worker_id``."""
    import optuna

    wid = os.getpid() if worker_id is None else worker_id
    seed = int(cfg.seed) + int(wid)
    opts = {k: v for k, v in cfg.sampler.items() if k != "name"}
    if cfg.sampler.get("name", "tpe") == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    return optuna.samplers.TPESampler(seed=seed, **opts)


def make_pruner(cfg: StudyConfig) -> Any:
    """MedianPruner over the intermediate evaluations (warm-up: a third of them), or no pruning."""
    import optuna

    opts = {k: v for k, v in cfg.pruner.items() if k != "name"}
    if cfg.pruner.get("name", "median") == "none":
        return optuna.pruners.NopPruner()
    if "n_warmup_steps" not in opts and cfg.mode == "defence":
        budget = cfg.n_timesteps or 0
        opts["n_warmup_steps"] = budget // 3
    return optuna.pruners.MedianPruner(**opts)


def create_study(cfg: StudyConfig, out_dir: str | os.PathLike = "tuning_runs", worker_id: int | None = None) -> Any:
    """Create or join the study (``load_if_exists=True``), with this worker's sampler and the pruner."""
    import optuna

    storage = make_storage(cfg.storage, out_dir)
    for attempt in range(5):
        try:
            return optuna.create_study(
                study_name=cfg.study_name,
                storage=storage,
                sampler=make_sampler(cfg, worker_id),
                pruner=make_pruner(cfg),
                direction=cfg.direction,
                load_if_exists=True,
            )
        except Exception:  # concurrent creation by another worker
            if attempt == 4:
                raise
            time.sleep(0.5 + attempt)
    raise AssertionError("unreachable")  # pragma: no cover


# ----------------------------------------------------------------------------------------------------------- sampling
def sample_params(trial: Any, space: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """Suggest one value per search-space entry; parameter names are the dotted keys."""
    out: dict[str, Any] = {}
    for key, spec in space.items():
        kind = spec["type"]
        if kind == "float":
            out[key] = trial.suggest_float(key, spec["low"], spec["high"], log=bool(spec.get("log")), step=spec.get("step"))
        elif kind == "int":
            out[key] = trial.suggest_int(key, spec["low"], spec["high"], log=bool(spec.get("log")), step=spec.get("step", 1))
        else:
            out[key] = trial.suggest_categorical(key, spec["choices"])
    return out


def apply_params(entry: Mapping[str, Any], params: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Write sampled ``params`` into a copy of a zoo entry (dotted paths, no shallow overwrite of policy_kwargs).

    ``attack.*`` keys go to the returned attack overrides instead (and into the entry's attack callback).
    """
    entry = copy.deepcopy(dict(entry))
    attack: dict[str, Any] = {}
    for key, value in params.items():
        parts = key.split(".")
        if parts[0] == "attack":
            attack[".".join(parts[1:])] = value
            continue
        node = entry
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = value
    if attack:
        for cb in entry.get("callback") or []:
            if isinstance(cb, Mapping):
                for kwargs in cb.values():
                    if isinstance(kwargs, dict) and isinstance(kwargs.get("attack"), dict):
                        kwargs["attack"].update(attack)
    return entry, attack


# ------------------------------------------------------------------------------------------------------- evaluations
def success_under(model: Any, cfg: RunConfig, attack: Any, n_episodes: int, seeds: tuple[int, ...]) -> float:
    """Success rate of ``model`` on ``cfg``'s env under ``attack`` (None = clean); restores the policy's attack."""
    from sb3_trustcomm.evaluation import get_policy_attack
    from sb3_trustcomm.plotting import SUCCESS_KEYS, metric
    from sb3_trustcomm.training import evaluate_model

    previous = get_policy_attack(model.policy)
    training = model.policy.training
    try:
        [result] = evaluate_model(model, cfg.env_id, [attack], n_episodes, seeds, cfg.env_kwargs)
    finally:
        if hasattr(model.policy, "set_attack"):
            model.policy.set_attack(previous)
        model.policy.train(training)
    return metric(result, SUCCESS_KEYS, default=0.0)


def _trial_eval_callback_base():
    from stable_baselines3.common.callbacks import BaseCallback

    return BaseCallback


class TrialEvalCallback(_trial_eval_callback_base()):  # type: ignore[misc]
    """Every ``eval_freq`` timesteps (at a rollout boundary), evaluate success under attack, report it to the trial
    at ``step=num_timesteps`` and stop training if the pruner says so (``self.is_pruned``)."""

    def __init__(self, trial: Any, cfg: RunConfig, attack: Any, eval_freq: int, n_episodes: int, seeds: tuple[int, ...]):
        super().__init__(0)
        self.trial, self.cfg, self.attack = trial, cfg, attack
        self.eval_freq, self.n_episodes, self.seeds = int(eval_freq), int(n_episodes), tuple(seeds)
        self.is_pruned = False
        self.last_value: float | None = None
        self._next = self.eval_freq
        self._stop = False

    def _on_step(self) -> bool:
        return not self._stop

    def _on_rollout_end(self) -> None:
        if self.model.num_timesteps < self._next:
            return
        self._next += self.eval_freq
        self.last_value = success_under(self.model, self.cfg, self.attack, self.n_episodes, self.seeds)
        self.trial.report(self.last_value, step=int(self.model.num_timesteps))
        print(
            f"[tune] trial {self.trial.number} at {self.model.num_timesteps} steps: success under attack "
            f"{self.last_value:.3f}",
            flush=True,
        )
        if self.trial.should_prune():
            self.is_pruned = True
            self._stop = True


def _guarded(attacked: float, clean: float, guard: float) -> float:
    return attacked if clean >= guard else attacked - 1.0


def check_search_space(cfg: StudyConfig, base_entry: Mapping[str, Any]) -> None:
    """Apply one value of every search-space key to the zoo entry and validate it, before trial 0: a typo'd key
    (``policy_kwargs.eta_trst``) is a :class:`ConfigError` naming ``search_space.<key>``, not a failed trial."""
    for key, spec in cfg.space.items():
        if spec["type"] == "categorical":
            values = list(spec["choices"])
        else:
            values = [spec["low"], spec["high"]]
            if spec["type"] == "int":
                values = [int(v) for v in values]
        for value in values:
            entry, attack = apply_params(base_entry, {key: value})
            try:
                if attack:
                    base = cfg.attack or {"name": "pgd"}
                    parse_attack_spec({**base, **attack}, cfg.source, "attack")
                else:
                    validate_entry(entry, cfg.env_id, str(cfg.zoo_path()), cfg.learner)
            except ConfigError as e:
                raise ConfigError(
                    cfg.source, f"search_space.{key}", value, f"does not fit {cfg.zoo_path()}: {e.key}: {e.reason}"
                ) from None


def _defence_objective(cfg: StudyConfig, trial: Any, base_entry: Mapping[str, Any]) -> float:
    import optuna

    params = sample_params(trial, cfg.space)
    entry, attack_overrides = apply_params(base_entry, params)
    if cfg.n_timesteps is not None:
        entry["n_timesteps"] = float(cfg.n_timesteps)
    run = validate_entry(entry, cfg.env_id, f"{cfg.source} (trial {trial.number})", cfg.learner)
    attack_spec = parse_attack_spec(
        {**(cfg.attack or (run.attack.to_dict() if run.attack else {"name": "pgd"})), **attack_overrides}, cfg.source
    )
    seed = int(cfg.seed) + trial.number
    env = run.make_env(seed=seed)
    model = run.build_model(env, seed=seed)
    cb = TrialEvalCallback(
        trial,
        run,
        attack_spec,
        max(1, run.n_timesteps // cfg.n_evaluations),
        cfg.n_eval_episodes,
        cfg.eval_seeds,
    )
    try:
        model.learn(run.n_timesteps, callback=[*run.build_callbacks(), cb])
    except (AssertionError, ValueError) as e:  # NaNs from extreme hyper-parameters
        trial.set_user_attr("error", str(e)[:500])
        raise optuna.TrialPruned() from e
    finally:
        env.close()
    if cb.is_pruned:
        raise optuna.TrialPruned()
    clean = success_under(model, run, None, cfg.n_eval_episodes, cfg.eval_seeds)
    attacked = success_under(model, run, attack_spec, cfg.n_eval_episodes, cfg.eval_seeds)
    trial.set_user_attr("clean_success", clean)
    trial.set_user_attr("attacked_success", attacked)
    trial.set_user_attr("guard_passed", bool(clean >= cfg.min_clean_success))
    trial.set_user_attr("num_timesteps", int(model.num_timesteps))
    trial.set_user_attr("seed", seed)
    return _guarded(attacked, clean, cfg.min_clean_success)


def _attack_objective(cfg: StudyConfig, trial: Any, run: RunConfig, model: Any) -> float:
    import optuna

    params = sample_params(trial, cfg.space)
    _, overrides = apply_params({}, params)
    spec = parse_attack_spec({**(cfg.attack or {"name": "pgd"}), **overrides}, cfg.source)
    values = []
    for k, seed in enumerate(cfg.eval_seeds):
        values.append(success_under(model, run, spec, cfg.n_eval_episodes, (seed,)))
        trial.report(float(sum(values) / len(values)), step=k)
        if trial.should_prune():
            raise optuna.TrialPruned()
    trial.set_user_attr("attack", spec.to_dict())
    return float(sum(values) / len(values))


def _git_sha() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, cwd=Path(__file__).parent
        )
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def run_study(
    cfg: StudyConfig,
    n_trials: int = 10,
    worker_id: int | None = None,
    out_dir: str | os.PathLike = "tuning_runs",
    max_total_trials: int | None = None,
    timeout: float | None = None,
) -> Any:
    """Run ``n_trials`` trials of ``cfg`` in this process (join the study if it exists); returns the study."""
    import optuna
    from optuna.study import MaxTrialsCallback
    from optuna.trial import TrialState

    cfg.validate()
    data = load_zoo_file(cfg.zoo_path())
    if cfg.env_id not in data:
        raise ConfigError(str(cfg.zoo_path()), cfg.env_id, cfg.env_id, "no entry for the study's env id")
    base_entry = data[cfg.env_id]
    check_search_space(cfg, base_entry)
    study = create_study(cfg, out_dir, worker_id)
    if "config" not in study.user_attrs:
        study.set_user_attr("config", {k: v for k, v in dataclasses.asdict(cfg).items() if k != "search_space"})
        study.set_user_attr("search_space", cfg.space)
        study.set_user_attr("git_sha", _git_sha())
        study.set_user_attr("command", " ".join(sys.argv))

    if cfg.mode == "attack":
        from sb3_trustcomm.training import load_model

        run = validate_entry(base_entry, cfg.env_id, str(cfg.zoo_path()), cfg.learner)
        model = load_model(cfg.model)

        def inner(trial: Any) -> float:
            return _attack_objective(cfg, trial, run, model)
    else:

        def inner(trial: Any) -> float:
            return _defence_objective(cfg, trial, base_entry)

    from sb3_trustcomm.tuning_faults import TrialLog, WorkerHeartbeat, fail_dead_trials

    failed = fail_dead_trials(study)
    if failed:
        print(f"[tune] marked {len(failed)} trial(s) of dead workers FAIL (retried once): {failed}", flush=True)
    counted = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.RUNNING)
    if max_total_trials is not None:
        done = len(study.get_trials(deepcopy=False, states=counted))
        if done >= max_total_trials:
            print(f"[tune] --max-total-trials {max_total_trials} already reached ({done} trials): nothing to run")
            return study
    heartbeat = WorkerHeartbeat(study)
    log = TrialLog(out_dir, cfg.direction)

    def objective(trial: Any) -> float:
        with heartbeat.beating(trial):
            return inner(trial)

    callbacks: list[Any] = [log, lambda study, trial: fail_dead_trials(study)]
    if max_total_trials is not None:
        callbacks.append(MaxTrialsCallback(max_total_trials, states=counted))
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    print(
        f"[tune] study {cfg.study_name!r} ({cfg.direction}) on {cfg.env_id}: {n_trials} trial(s) in this worker, "
        f"{len(study.trials)} in the study so far; trial log {log.csv_path}",
        flush=True,
    )
    study.optimize(objective, n_trials=n_trials, timeout=timeout, callbacks=callbacks, gc_after_trial=True)
    log.plots(study)
    return study


def print_summary(study: Any) -> None:
    """Trial counts by state and the best trial."""
    from collections import Counter

    counts = Counter(t.state.name for t in study.trials)
    print(f"study {study.study_name!r}: {dict(counts)}")
    try:
        best = study.best_trial
    except ValueError:
        print("no completed trial yet")
        return
    value = best.value if best.value is not None else math.nan
    print(f"best trial {best.number}: value={value:.4g} params={best.params} attrs={best.user_attrs}")
