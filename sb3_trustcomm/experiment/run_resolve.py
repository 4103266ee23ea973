"""What a user points ``trustcomm evaluate`` / ``render`` at: a model zip, a ``trustcomm train`` run folder, or an
rl-zoo run folder (``logs/<algo>/<Env>_<n>/`` written by ``python -m sb3_trustcomm.experiment.zoo``).

:func:`resolve_run` finds the model file, the env id, the env kwargs of the config the model was trained with, the
learner and the VecNormalize statistics, from whichever layout it finds; every problem comes back as one message
naming the file (``RunInfo.error``) instead of a traceback.

rl-zoo layout (rl_zoo3 2.9)::

    logs/trustcomm_ppo/TrustComm-CommRelay-v0_1/
        TrustComm-CommRelay-v0.zip        # final model (best_model.zip with an EvalCallback)
        TrustComm-CommRelay-v0/args.yml   # the trainer's arguments (algo, env, ...), an OrderedDict in YAML
        TrustComm-CommRelay-v0/config.yml # the hyper-parameters used (env_kwargs, normalize, ...)
        TrustComm-CommRelay-v0/vecnormalize.pkl   # only with normalize
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from sb3_trustcomm.config import LEARNERS, POLICY_TO_METHOD, ConfigError, load_config, method_of

__all__ = ["RunInfo", "beside_eval_json", "model_method", "read_zoo_yaml", "resolve_run"]

#: a campaign stage folder's evaluation, one level up (``<cell>/pretrain`` -> ``<cell>/zero_shot.json``)
STAGE_EVAL_JSON = {"pretrain": "zero_shot.json", "retrain": "retrain_eval.json"}


class _ZooLoader(yaml.SafeLoader):
    """SafeLoader that also reads rl-zoo's ``!!python/object/apply:collections.OrderedDict`` (as a plain dict)."""


def _ordered_dict(loader: yaml.SafeLoader, node: yaml.Node) -> dict[str, Any]:
    [pairs] = loader.construct_sequence(node, deep=True) or [[]]
    return {k: v for k, v in pairs}


_ZooLoader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", _ordered_dict)


def read_zoo_yaml(path: str | os.PathLike) -> dict[str, Any]:
    """An rl-zoo ``args.yml`` / ``config.yml`` as a dict (no arbitrary Python objects are built)."""
    try:
        with open(path) as f:
            data = yaml.load(f, Loader=_ZooLoader)
    except (OSError, yaml.YAMLError, ValueError, TypeError) as exc:
        raise ConfigError(str(path), "<file>", str(path), f"not a readable rl-zoo YAML file: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(str(path), "<top level>", type(data).__name__, "expected a mapping")
    return data


def model_method(model: Any) -> str | None:
    """The communication method of a loaded model, from its policy class and its graph (``trustcomm_complete`` for a
    TrustComm policy with ``graph: complete``; :func:`~sb3_trustcomm.config.method_of`); None for a foreign policy."""
    policy = getattr(model, "policy", None)
    for klass in type(policy).__mro__:
        if klass.__name__ in POLICY_TO_METHOD:
            config = getattr(policy, "_net_config", None)
            return method_of(klass.__name__, getattr(config, "graph", None))
    return None


@dataclass
class RunInfo:
    """Everything needed to evaluate / render a trained model; ``error`` set instead when something is wrong."""

    model_path: Path
    env_id: str | None = None
    env_kwargs: dict[str, Any] | None = None
    learner: str | None = None
    meta: dict[str, Any] | None = None
    meta_path: Path | None = None
    vec_normalize: Path | None = None
    layout: str = "zip"
    error: str | None = None


def _zoo_params_dir(folder: Path) -> Path | None:
    found = sorted(p.parent for p in folder.glob("*/args.yml"))
    return found[0] if found else None


def _resolve_zoo(folder: Path, model_path: Path | None, env_arg: str | None) -> RunInfo:
    params = _zoo_params_dir(folder)
    assert params is not None
    try:
        args = read_zoo_yaml(params / "args.yml")
        hyper = read_zoo_yaml(params / "config.yml") if (params / "config.yml").is_file() else {}
    except ConfigError as exc:
        return RunInfo(folder, error=str(exc), layout="zoo")
    env_id = env_arg or args.get("env")
    algo = str(args.get("algo", ""))
    learner = algo.rsplit("_", 1)[-1] if algo.rsplit("_", 1)[-1] in LEARNERS else None
    if model_path is None:
        candidates = [folder / f"{params.name}.zip", folder / "best_model.zip"]
        model_path = next((c for c in candidates if c.is_file()), None)
        if model_path is None:
            return RunInfo(folder, error=f"rl-zoo run folder {str(folder)!r} has no {params.name}.zip nor best_model.zip")
    env_kwargs = hyper.get("env_kwargs") if isinstance(hyper.get("env_kwargs"), dict) else None
    if isinstance(args.get("env_kwargs"), dict):  # --env-kwargs of the zoo command line win, as in the zoo
        env_kwargs = {**(env_kwargs or {}), **args["env_kwargs"]}
    vec = params / "vecnormalize.pkl"
    meta = {"env_id": env_id, "learner": learner, "zoo_algo": algo, "method": None, "attack": _zoo_attack(hyper)}
    return RunInfo(model_path, env_id, env_kwargs, learner, meta, params / "args.yml", vec if vec.is_file() else None, "zoo")


def _zoo_attack(hyper: dict[str, Any]) -> Any:
    """The attack of the zoo entry's AttackCallback (the default attack of ``evaluate``), or None."""
    from sb3_trustcomm.config import ATTACK_CALLBACK_NAMES

    callbacks = hyper.get("callback") or []
    for item in callbacks if isinstance(callbacks, list) else [callbacks]:
        if isinstance(item, dict):
            for name, kwargs in item.items():
                if name in ATTACK_CALLBACK_NAMES and isinstance(kwargs, dict):
                    return kwargs.get("attack")
    return None


def beside_eval_json(run_dir: str | os.PathLike) -> Path | None:
    """The evaluation shipped beside a run folder's model: ``<run>/eval.json``, else a campaign stage folder's JSON
    (:data:`STAGE_EVAL_JSON`); None when there is none."""
    run_dir = Path(run_dir)
    stage = STAGE_EVAL_JSON.get(run_dir.name)
    candidates = [run_dir / "eval.json", *([run_dir.parent / stage] if stage else [])]
    return next((c for c in candidates if c.is_file()), None)


def resolve_run(model_arg: str | os.PathLike, env_arg: str | None = None, config_arg: str | None = None) -> RunInfo:
    """Resolve a model argument (see the module docstring). ``env_arg`` / ``config_arg`` override what is found."""
    from sb3_trustcomm.experiment.training import CheckpointError, read_json_file

    path = Path(model_arg)
    if path.is_dir():
        if (path / "model.zip").is_file() or (path / "run.json").is_file():
            path = path / "model.zip"
        elif _zoo_params_dir(path) is not None:
            info = _resolve_zoo(path, None, env_arg)
            return _with_config(info, config_arg)
        else:
            return RunInfo(path, error=f"{str(model_arg)!r} is neither a trustcomm run folder (model.zip, run.json) nor an "
                           "rl-zoo run folder (<Env>/args.yml)")  # fmt: skip
    if not path.is_file():
        return RunInfo(path, error=f"model {str(model_arg)!r} not found (give a .zip, a run folder or an rl-zoo run folder)")
    if _zoo_params_dir(path.parent) is not None and not (path.parent / "run.json").is_file():
        return _with_config(_resolve_zoo(path.parent, path, env_arg), config_arg)
    run_json = path.parent / "run.json"
    meta = None
    if run_json.is_file():
        try:
            meta = read_json_file(run_json, "run metadata", ("env_id",))
        except CheckpointError as exc:
            return RunInfo(path, error=str(exc))
    env_id = env_arg or (meta or {}).get("env_id")
    vec = path.parent / "vecnormalize.pkl"
    info = RunInfo(
        path,
        env_id,
        None,
        (meta or {}).get("learner"),
        meta,
        run_json if meta else None,
        vec if vec.is_file() else None,
        "trustcomm" if meta else "zip",
    )
    if config_arg is None and meta and (path.parent / "config.yml").is_file():
        config_arg = str(path.parent / "config.yml")
    return _with_config(info, config_arg)


def _with_config(info: RunInfo, config_arg: str | None) -> RunInfo:
    if info.error:
        return info
    if info.env_id is None:
        info.error = f"--env is required: no env id is recorded next to {str(info.model_path)!r}"
        return info
    if config_arg is not None:
        info.env_kwargs = load_config(config_arg, info.env_id, info.learner).env_kwargs
    return info
