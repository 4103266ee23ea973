"""Running one campaign cell: its stages in order, each resumable and each marked done atomically.

Layout of a cell folder (``<out>/<env-slug>/<method>/s<seed>/``)::

    cell.json             the cell, spec, git commit, command; rewritten at the end with per-stage wall times
    pretrain/             a ``trustcomm train`` run folder (run.json, config.yml, checkpoints/, model.zip, ...)
    pretrain/ceiling.json the stop callback's evaluations and, once it stopped, why (``ceiling`` or ``budget``)
    pretrain/done.json    written last: the stage is complete
    zero_shot.json        evaluation of pretrain/model.zip (written atomically, so its presence means done)
    retrain/  retrain/done.json  retrain_eval.json
                          (zero_shot / retrain use pretrain/model.zip, or ``retrain.init_from``'s checkpoint)

A stage whose marker exists is skipped; a training stage with a checkpoint resumes from it
(:func:`sb3_trustcomm.experiment.training.train` with ``resume=True``), so a cell killed anywhere reaches the same number of
timesteps as a clean run.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from sb3_trustcomm.experiment.campaign.spec import CampaignSpec, Cell
from sb3_trustcomm.experiment.logs import training_wall_s
from sb3_trustcomm.experiment.provenance import git_commit
from sb3_trustcomm.io import atomic_write_bytes, atomic_write_json

__all__ = ["CeilingStopCallback", "cell_progress", "run_cell", "training_wall_s"]

BEST_MODEL = "best_model.zip"  # pretrain.keep: best -- the best evaluated model so far (becomes model.zip at the end)
LAST_MODEL = "last_model.zip"  # the model training ended with, once model.zip is the best one


def _read(path: Path) -> dict[str, Any] | None:
    return json.loads(path.read_text()) if path.is_file() else None


class CeilingStopCallback(BaseCallback):
    """Stop pretraining once the deterministic test success reaches ``target`` (planner ceiling minus a margin).

    Every ``eval_freq`` timesteps, at a rollout boundary (after the policy update, before any new env step), the model
    is evaluated clean and greedily on ``n_episodes`` episodes per seed of ``seeds`` (the same episodes every time).
    Evaluations are appended to ``state_path`` (atomically), so a resumed run keeps its history; once success
    ``>= target`` the file records ``stopped_by: "ceiling"`` and the next ``on_step`` returns False, which ends
    ``learn`` before that rollout is trained on. ``target=None`` only records the curve (no early stop).
    ``n_envs``: episodes per seed block in lockstep (the campaign passes ``evaluation.n_envs``, capped at
    ``n_episodes``); clean, the outcomes are those of ``n_envs=1`` (``tests/test_vectorised_eval.py``).
    ``keep_best`` (``pretrain.keep: best``): every evaluation that beats the best so far saves the model to
    ``best_model.zip`` beside ``state_path`` (atomically) and records ``best: {timesteps, success}``; the stage then
    ships that model instead of the last one (:func:`_finish_pretrain`). The pick uses only the pretraining
    evaluation's seeds, never the test seeds, as SB3's ``EvalCallback(best_model_save_path=...)`` does.
    """

    def __init__(
        self,
        cfg: Any,
        target: float | None,
        eval_freq: int,
        n_episodes: int,
        seeds: list[int],
        state_path,
        n_envs: int = 1,
        keep_best: bool = False,
    ):
        super().__init__(0)
        self.n_envs = max(1, min(int(n_envs), int(n_episodes)))
        self.keep_best = bool(keep_best)
        self.cfg, self.target = cfg, target
        self.eval_freq, self.n_episodes, self.seeds = int(eval_freq), int(n_episodes), list(seeds)
        self.state_path = Path(state_path)
        self.state: dict[str, Any] = {"target": target, "evals": [], "stopped_by": None, "stopped_at": None}
        self._stop = False

    def _on_training_start(self) -> None:
        self.state = _read(self.state_path) or self.state
        self._stop = self.state.get("stopped_by") == "ceiling"

    def _on_rollout_start(self) -> None:
        n = int(self.model.num_timesteps)
        done = [e["timesteps"] for e in self.state["evals"]]
        if n == 0 or n < (max(done, default=0) // self.eval_freq + 1) * self.eval_freq:
            return
        from sb3_trustcomm.experiment.tuning import success_under

        t0 = time.perf_counter()
        success = success_under(self.model, self.cfg, None, self.n_episodes, tuple(self.seeds), n_envs=self.n_envs)
        self.state["evals"].append({"timesteps": n, "success": success, "wall_s": time.perf_counter() - t0})
        best = self.state.get("best")
        if self.keep_best and (best is None or success > best["success"]):
            from sb3_trustcomm.io import atomic_save_model

            # a checkpoint first: a resume after a kill restarts from this step and keeps this best (a resume forgets
            # every evaluation after its checkpoint, and the best with it); then the model, then the record
            self._checkpoint()
            atomic_save_model(self.model, self.state_path.parent / BEST_MODEL)
            self.state["best"] = {"timesteps": n, "success": success}
        if self.target is not None and success >= self.target:
            self._checkpoint()  # a resume after a kill restarts from exactly the model that reached the target
            self.state.update(stopped_by="ceiling", stopped_at=n)
            self._stop = True
        atomic_write_json(self.state_path, self.state)
        if self.logger is not None:
            self.logger.record("campaign/test_success", success)

    def _on_step(self) -> bool:
        return not self._stop

    def _checkpoint(self) -> None:
        """A checkpoint of the model now, like the run's own (``checkpoints/``, monitor positions recorded)."""
        from sb3_trustcomm.experiment.training import AtomicCheckpointCallback

        run_dir = self.state_path.parent
        monitor = run_dir / "monitor"
        saver = AtomicCheckpointCallback(1, run_dir / "checkpoints", monitor_dir=monitor if monitor.is_dir() else None)
        saver.model = self.model
        saver.save_now()


def _train_stage(spec: CampaignSpec, cell: Cell, stage: str, run_dir: Path, init_from: Path | None) -> dict[str, Any]:
    from sb3_trustcomm.experiment.training import read_latest_checkpoint, train

    cfg = spec.run_config(cell, stage)
    latest = read_latest_checkpoint(run_dir / "checkpoints")
    resume = latest is not None and (run_dir / "run.json").is_file()
    extra = []
    stopper = None
    if stage == "pretrain":
        state = _read(run_dir / "ceiling.json")
        if state is not None:  # forget evaluations the resumed run will redo (or all of them on a fresh start)
            start = int(latest["num_timesteps"]) if resume else -1
            state["evals"] = [e for e in state["evals"] if e["timesteps"] <= start]
            if state.get("stopped_at") is not None and state["stopped_at"] > start:
                state.update(stopped_by=None, stopped_at=None)
            if (state.get("best") or {}).get("timesteps", -1) > start:  # saved by the run being redone: forget it
                state["best"] = None
                (run_dir / BEST_MODEL).unlink(missing_ok=True)
            atomic_write_json(run_dir / "ceiling.json", state)
        sc = spec.scenario(cell.env_id)
        p = spec.pretrain
        target = None if sc.ceiling is None else sc.ceiling - float(p["margin"])
        stopper = CeilingStopCallback(
            cfg,
            target,
            p["eval_freq"],
            p["eval_episodes"],
            p["eval_seeds"],
            run_dir / "ceiling.json",
            n_envs=spec.evaluation.get("n_envs", 1),
            keep_best=p["keep"] == "best",
        )
        extra.append(stopper)
        if state and state.get("stopped_by") == "ceiling" and (run_dir / "model.zip").is_file():
            return _finish_pretrain(run_dir, cfg, state)  # stopped, then killed before done.json: nothing to train
    t0 = time.perf_counter()
    model = train(
        cfg,
        run_dir,
        seed=cell.seed,
        total_timesteps=cfg.n_timesteps,
        checkpoint_freq=spec.checkpoint_freq,
        resume=resume,
        force=not resume,  # a cell killed before its first checkpoint starts afresh (train refuses reuse otherwise)
        extra_callbacks=extra,
        init_from=None if resume else init_from,
        log_every_s=60.0,
    )
    info: dict[str, Any] = {
        "num_timesteps": int(model.num_timesteps),
        "resumed": resume,
        "last_segment_wall_s": time.perf_counter() - t0,
    }
    if stopper is not None:
        return {**_finish_pretrain(run_dir, cfg, stopper.state), **info}
    return info


def _finish_pretrain(run_dir: Path, cfg: Any, state: dict[str, Any]) -> dict[str, Any]:
    """Record why pretraining ended; with a ``best`` record (``pretrain.keep: best``), ``model.zip`` becomes the best
    evaluated model and the last one stays as ``last_model.zip`` (idempotent: a kill between the two renames is
    finished by the next call)."""
    if state.get("stopped_by") is None:
        state.update(stopped_by="budget", stopped_at=cfg.n_timesteps)
        atomic_write_json(run_dir / "ceiling.json", state)
    evals = state.get("evals") or []
    out = {
        "stopped_by": state["stopped_by"],
        "stopped_at": state["stopped_at"],
        "target": state.get("target"),
        "last_test_success": evals[-1]["success"] if evals else None,
    }
    best = state.get("best")
    if best is not None and (run_dir / BEST_MODEL).is_file():
        if not (run_dir / LAST_MODEL).is_file():
            os.replace(run_dir / "model.zip", run_dir / LAST_MODEL)
        atomic_write_bytes(run_dir / "model.zip", (run_dir / BEST_MODEL).read_bytes())
        out.update(kept="best", best_timesteps=best["timesteps"], best_test_success=best["success"])
    return out


def _eval_stage(spec: CampaignSpec, cell: Cell, model_path: Path) -> dict[str, Any]:
    """Clean once, then every attack for every attacker count of the scenario (same seeds: the same episodes).

    A white-box attack that needs modules the method lacks (``adaptive_pgd`` or ``mimic`` on MAGIC: no TrustNet) is
    recorded as a row with ``not_applicable`` (the error text) instead of a success rate; the report prints ``n/a``.
    """
    import copy

    from sb3_trustcomm.comm.view import MissingModuleError
    from sb3_trustcomm.evaluation import evaluate
    from sb3_trustcomm.experiment.training import load_model

    cfg = spec.run_config(cell, "pretrain")
    env_kwargs = copy.deepcopy(cfg.env_kwargs)
    (env_kwargs.get("config") or {}).pop("attackers", None)  # drawn per episode: n_attackers below
    model = load_model(model_path, learner=spec.learner)
    ev = spec.evaluation
    t0 = time.perf_counter()
    rows = []
    counts = spec.scenario(cell.env_id).attackers
    for k_index, k in enumerate(counts):
        conditions = ([None] if k_index == 0 else []) + list(spec.attacks)
        for attack in conditions:
            label = "clean" if attack is None else attack.label()
            try:
                result = evaluate(
                    model,
                    cell.env_id,
                    attack=None if attack is None else attack.to_dict(),
                    n_episodes=ev["n_episodes"],
                    seeds=ev["seeds"],
                    env_kwargs=env_kwargs,
                    n_attackers=k,
                    label=label,
                    n_envs=ev.get("n_envs", 1),
                )
            except MissingModuleError as e:
                rows.append({"attack_label": label, "n_attackers_requested": k, "not_applicable": str(e)})
                continue
            rows.append({**result.to_dict(), "attack_label": label, "n_attackers_requested": k})
    return {
        "model": str(model_path),
        "env_id": cell.env_id,
        "method": cell.method,
        "seed": cell.seed,
        "n_episodes": ev["n_episodes"],
        "seeds": ev["seeds"],
        "env_kwargs": env_kwargs,
        "results": rows,
        "wall_s": time.perf_counter() - t0,
    }


def run_cell(spec: CampaignSpec, cell: Cell, command: str | None = None, log: Any = print) -> dict[str, Any]:
    """Run every missing stage of ``cell`` (see the module docstring); returns the cell summary (also cell.json)."""
    import torch

    torch.set_num_threads(spec.threads)
    cell_dir = spec.cell_dir(cell)
    cell_dir.mkdir(parents=True, exist_ok=True)
    summary = _read(cell_dir / "cell.json") or {
        "cell": cell.key,
        "env": cell.env_id,
        "method": cell.method,
        "seed": cell.seed,
        "spec": spec.source,
        "campaign": spec.name,
        "git_commit": git_commit(),
        "command": command or f"trustcomm campaign run --spec {spec.source}",
        "stages": {},
        "segments": 0,
    }
    summary["segments"] = int(summary.get("segments", 0)) + 1
    atomic_write_json(cell_dir / "cell.json", summary)
    stages = spec.scenario(cell.env_id).stages
    for stage in stages:
        if stage in summary["stages"] and summary["stages"][stage].get("done"):
            continue
        t0 = time.perf_counter()
        log(f"[{cell.key}] {stage}")
        if stage in ("pretrain", "retrain"):
            run_dir = cell_dir / stage
            init = spec.init_model(cell) if stage == "retrain" else spec.pretrain_init(cell)
            info = _train_stage(spec, cell, stage, run_dir, init)
            info["wall_s"] = training_wall_s(run_dir)
            atomic_write_json(run_dir / "done.json", info)
        else:
            source = spec.init_model(cell) if stage == "zero_shot" else cell_dir / "retrain" / "model.zip"
            payload = _eval_stage(spec, cell, source)
            atomic_write_json(cell_dir / f"{stage}.json", payload)
            info = {"wall_s": payload["wall_s"], "n_results": len(payload["results"])}
        info["done"] = True
        info["segment_wall_s"] = time.perf_counter() - t0
        summary["stages"][stage] = info
        atomic_write_json(cell_dir / "cell.json", summary)
    summary["done"] = True
    atomic_write_json(cell_dir / "cell.json", summary)
    return summary


def cell_progress(spec: CampaignSpec, cell: Cell) -> dict[str, Any]:
    """What a cell folder says now: finished stages, the stage in progress and its latest checkpoint's timesteps."""
    from sb3_trustcomm.experiment.training import read_latest_checkpoint

    cell_dir = spec.cell_dir(cell)
    summary = _read(cell_dir / "cell.json") or {"stages": {}}
    done = [s for s, v in summary.get("stages", {}).items() if v.get("done")]
    steps = 0
    for stage in ("pretrain", "retrain"):
        if stage in done:
            steps += int(summary["stages"][stage].get("num_timesteps", 0))
        else:
            latest = read_latest_checkpoint(cell_dir / stage / "checkpoints")
            steps += int(latest["num_timesteps"]) if latest else 0
    todo = [s for s in spec.scenario(cell.env_id).stages if s not in done]
    return {"done_stages": done, "stage": todo[0] if todo else None, "steps": steps, "summary": summary}
