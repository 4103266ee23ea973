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

Study configs and search spaces: :mod:`~sb3_trustcomm.experiment.study`; storages, samplers and pruners:
:mod:`~sb3_trustcomm.experiment.storage`. This module holds what a trial runs: the evaluation under attack, the
pruning callback, the two objectives and :func:`run_study`.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
from collections.abc import Mapping
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from sb3_trustcomm.config import ConfigError, RunConfig, load_zoo_file, parse_attack_spec, validate_entry
from sb3_trustcomm.experiment.provenance import git_commit
from sb3_trustcomm.experiment.storage import create_study
from sb3_trustcomm.experiment.study import StudyConfig, apply_params, check_search_space, sample_params

__all__ = ["TrialEvalCallback", "print_summary", "run_study", "success_under"]


# ------------------------------------------------------------------------------------------------------- evaluations
def success_under(model: Any, cfg: RunConfig, attack: Any, n_episodes: int, seeds: tuple[int, ...], n_envs: int = 1) -> float:
    """Success rate of ``model`` on ``cfg``'s env under ``attack`` (None = clean); restores the policy's attack.
    ``n_envs``: episodes of a seed block played in lockstep (the same episodes and, clean, the same outcomes)."""
    from sb3_trustcomm.evaluation import get_policy_attack
    from sb3_trustcomm.evaluation.results import SUCCESS_KEYS, metric
    from sb3_trustcomm.experiment.training import evaluate_model

    previous = get_policy_attack(model.policy)
    training = model.policy.training
    try:
        vec_normalize = model.get_vec_normalize_env()  # a `normalize` entry: evaluate on normalised observations too
        [result] = evaluate_model(
            model, cfg.env_id, [attack], n_episodes, seeds, cfg.env_kwargs, vec_normalize=vec_normalize, n_envs=n_envs
        )
    finally:
        if hasattr(model.policy, "set_attack"):
            model.policy.set_attack(previous)
        model.policy.train(training)
    return metric(result, SUCCESS_KEYS, default=0.0)


class TrialEvalCallback(BaseCallback):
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


def _check_before_trials(cfg: StudyConfig, base_entry: Mapping[str, Any]) -> Any:
    """Before the study is created or a trial runs: the trained entry builds (defence: env, model, callbacks, as
    :func:`~sb3_trustcomm.experiment.training.check_trainable`) and the objective's attack fits the policy (e.g. no
    ``adaptive_pgd`` on MAGIC), so a study that cannot score a trial fails with one error, not once per trial.
    Returns the model attacked by an attack study (loaded once), else None."""
    from sb3_trustcomm.experiment.training import check_attacks_fit, check_trainable, load_model

    if cfg.mode == "attack":
        model = load_model(cfg.model)
        check_attacks_fit(model, [parse_attack_spec(cfg.attack or {"name": "pgd"}, cfg.source)])
        return model
    entry = dict(base_entry)
    if cfg.n_timesteps is not None:
        entry["n_timesteps"] = float(cfg.n_timesteps)
    run = validate_entry(entry, cfg.env_id, str(cfg.zoo_path()), cfg.learner)
    attack = cfg.attack or (run.attack.to_dict() if run.attack else {"name": "pgd"})
    check_attacks_fit(check_trainable(run), [parse_attack_spec(attack, cfg.source)])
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
    model = _check_before_trials(cfg, base_entry)
    study = create_study(cfg, out_dir, worker_id)
    if "config" not in study.user_attrs:
        study.set_user_attr("config", {k: v for k, v in dataclasses.asdict(cfg).items() if k != "search_space"})
        study.set_user_attr("search_space", cfg.space)
        study.set_user_attr("git_sha", git_commit())
        study.set_user_attr("command", " ".join(sys.argv))

    if cfg.mode == "attack":
        run = validate_entry(base_entry, cfg.env_id, str(cfg.zoo_path()), cfg.learner)

        def inner(trial: Any) -> float:
            return _attack_objective(cfg, trial, run, model)
    else:

        def inner(trial: Any) -> float:
            return _defence_objective(cfg, trial, base_entry)

    from sb3_trustcomm.experiment.tuning_faults import TrialLog, WorkerHeartbeat, fail_dead_trials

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

    from sb3_trustcomm.experiment.progress import Rate, format_duration

    pace = Rate(n_trials)
    ended: list[int] = []

    def report(study: Any, trial: Any) -> None:  # one line per finished trial of this worker, with the ETA of the rest
        ended.append(trial.number)
        value = "" if trial.value is None else f" value {trial.value:.4g}"
        left = f", timeout in {format_duration(timeout - pace.elapsed())}" if timeout is not None else ""
        print(f"[tune] trial {trial.number} {trial.state.name.lower()}{value}; this worker: "
              f"{pace.describe(len(ended), 'trials')}{left}", flush=True)  # fmt: skip

    callbacks: list[Any] = [log, lambda study, trial: fail_dead_trials(study), report]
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
