"""rl-baselines3-zoo integration: register our algorithms in the zoo, then run the zoo's own trainer.

``python -m rl_zoo3.train`` has frozen ``--algo`` choices and cannot register third-party algorithms via
``--gym-packages``; the zoo's documented way (its SBX guide) is a wrapper that adds entries to ``rl_zoo3.utils.ALGOS``
(one dict object shared by ``train.py`` and ``exp_manager.py``) before calling ``rl_zoo3.train.train()``::

    python -m sb3_trustcomm.experiment.zoo --algo trustcomm_ppo --env TrustComm/CommRelay-v0 \\
        -conf zoo_configs/trustcomm_ppo.yml -n 300
    python -m sb3_trustcomm.experiment.zoo --algo magic_ppo --env TrustComm/Intersection-v1 -conf zoo_configs/magic_ppo.yml \\
        -optimize --n-trials 10 --storage logs/study.log --study-name magic

Zoo algorithm names are ``<method>_<learner>`` (``trustcomm_ppo``, ``magic_ppo``, ``ic3net_ppo``, ``nocomm_ppo``
and the ``*_a2c`` variants), all aliases of :class:`TrustCommPPO` / :class:`TrustCommA2C`: the method is carried by the
config's ``policy`` key, and the name keeps log folders and Optuna samplers apart per method.

The zoo's replay tools get our names too (rl-zoo's ``enjoy`` / ``record_video`` have frozen ``--algo`` choices)::

    python -m sb3_trustcomm.experiment.zoo enjoy --algo trustcomm_ppo --env TrustComm/CommRelay-v0 -f logs -n 200 --no-render
    python -m sb3_trustcomm.experiment.zoo record_video --algo trustcomm_ppo --env TrustComm/CommRelay-v0 -f logs -n 100
    trustcomm evaluate logs/trustcomm_ppo/TrustComm-CommRelay-v0_1      # a zoo run folder, under attack

Before training, the entry (``-conf`` + ``--env``) goes through the package's validator, so a typo or an unsafe
``normalize`` is a config error naming the key before any env is built (rl-zoo would pass it on as a ``TypeError``).

For ``-optimize`` we register samplers that draw exactly what the method uses, under ``trustcomm tune``'s names
(:func:`zoo_search_space`: ``policy_kwargs.eta_trust``, ``learning_rate``, ``ent_coef``, ``tom_coef``, ``trust_coef``),
so studies of both tuners are comparable and no dead parameter (the zoo's ``net_arch`` / ``activation_fn``) is stored.
rl-zoo merges a sampler's output into the YAML hyper-parameters with a *shallow* ``dict.update``, so the sampler
returns the entry's complete ``policy_kwargs`` with the sampled keys merged in. rl-zoo's objective is the mean eval
reward, unseeded; ``trustcomm tune`` is the package's own study with a success-under-attack objective.
"""

from __future__ import annotations

import sys
from typing import Any

from sb3_trustcomm.config import METHODS

__all__ = ["METHOD_POLICY_KWARGS", "ZOO_ALGOS", "main", "register", "zoo_search_space"]

#: static policy kwargs re-added by the samplers (rl-zoo's shallow merge would drop the YAML's)
METHOD_POLICY_KWARGS: dict[str, dict[str, Any]] = {
    "trustcomm": {"msg_dim": 16},
    "magic": {"msg_dim": 16},
    "ic3net": {"msg_dim": 16},
    "nocomm": {},
    "ame": {"msg_dim": 16},
    "trustcomm_robust": {"msg_dim": 16},
    "trustcomm_complete": {"msg_dim": 16, "graph": "complete"},
    "magic_complete": {"msg_dim": 16, "graph": "complete"},
}


def _zoo_algos() -> dict[str, type]:
    from sb3_trustcomm.a2c_trustcomm import TrustCommA2C
    from sb3_trustcomm.ppo_trustcomm import TrustCommPPO

    out: dict[str, type] = {}
    for method in METHODS:
        out[f"{method}_ppo"] = TrustCommPPO
        out[f"{method}_a2c"] = TrustCommA2C
    return out


ZOO_ALGOS = tuple(f"{m}_{learner}" for m in METHODS for learner in ("ppo", "a2c"))


#: policy_kwargs of the YAML entry being trained (set by :func:`main` from ``-conf`` / ``--env``): the samplers
#: return them whole, with the sampled keys merged in, because rl-zoo's merge is shallow
_ENTRY_POLICY_KWARGS: dict[str, dict[str, Any]] = {}


def zoo_search_space(method: str) -> dict[str, dict[str, Any]]:
    """The part of ``trustcomm tune``'s default search space the method uses, under the same parameter names
    (``policy_kwargs.eta_trust``, ``learning_rate``, ``ent_coef``, ``tom_coef``, ``trust_coef``): a policy kwarg
    only if the method's network reads it, an auxiliary-loss weight only if the network has that loss."""
    from sb3_trustcomm.common.aux import AUX_COEFS
    from sb3_trustcomm.config import policy_class
    from sb3_trustcomm.config.registry import _policy_params
    from sb3_trustcomm.experiment.study import DEFAULT_SEARCH_SPACE

    pcls = policy_class(METHODS[method])
    kwargs = (_policy_params(pcls)[0] or set()) if pcls is not None else set()
    network = getattr(pcls, "network_class", None)
    try:
        aux = set(network.supported_aux_terms.fget(None))  # type: ignore[union-attr]
    except Exception:  # no network, or a property that needs an instance: assume every term
        aux = set(AUX_COEFS)
    coefs = {AUX_COEFS[t] for t in aux if t in AUX_COEFS}
    space = {}
    for key, spec in DEFAULT_SEARCH_SPACE.items():
        head, _, leaf = key.partition(".")
        if head == "policy_kwargs" and leaf not in kwargs:
            continue
        if key in AUX_COEFS.values() and key not in coefs:
            continue
        space[key] = dict(spec)
    return space


def _nest(method: str, params: dict[str, Any]) -> dict[str, Any]:
    """Flat tune-style names -> zoo hyper-parameters (``policy_kwargs`` complete, see ``_ENTRY_POLICY_KWARGS``)."""
    out: dict[str, Any] = {}
    policy_kwargs = dict(_ENTRY_POLICY_KWARGS.get(method, METHOD_POLICY_KWARGS[method]))
    for key, value in params.items():
        head, _, leaf = key.partition(".")
        if head == "policy_kwargs" and leaf:
            policy_kwargs[leaf] = value
        else:
            out[key] = value
    out["policy_kwargs"] = policy_kwargs
    return out


def _make_sampler(method: str, learner: str):
    def sampler(trial: Any, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
        from sb3_trustcomm.experiment.study import sample_params

        return _nest(method, sample_params(trial, zoo_search_space(method)))

    sampler.__name__ = f"sample_{method}_{learner}_params"
    return sampler


def _make_converter(method: str, learner: str):
    def converter(params: dict[str, Any]) -> dict[str, Any]:
        return _nest(method, dict(params))

    return converter


def register() -> list[str]:
    """Add our algorithms, samplers and converters to rl-zoo's dicts (in place; idempotent). Returns the names."""
    import rl_zoo3.hyperparams_opt as hpo
    import rl_zoo3.utils as zoo_utils

    import sb3_trustcomm.envs  # noqa: F401  (registers the TrustComm/* ids)
    from sb3_trustcomm.envs.toy import register_toy

    register_toy()
    for name, cls in _zoo_algos().items():
        method, learner = name.rsplit("_", 1)
        zoo_utils.ALGOS[name] = cls
        hpo.HYPERPARAMS_SAMPLER[name] = _make_sampler(method, learner)
        hpo.HYPERPARAMS_CONVERTER[name] = _make_converter(method, learner)
    return list(ZOO_ALGOS)


def _arg(argv: list[str], *names: str) -> str | None:
    for i, a in enumerate(argv):
        for name in names:
            if a == name and i + 1 < len(argv):
                return argv[i + 1]
            if a.startswith(name + "="):
                return a.split("=", 1)[1]
    return None


def _precheck(argv: list[str]) -> None:
    """Validate the YAML entry with the package's validator before the zoo builds anything (typos, ``normalize``
    forms that would corrupt the 0/1 keys), and remember its ``policy_kwargs`` for the samplers."""
    from sb3_trustcomm.config import ConfigError, load_config

    conf, env_id, algo = _arg(argv, "-conf", "--conf-file"), _arg(argv, "--env"), _arg(argv, "--algo") or "ppo"
    if conf is None or env_id is None or algo not in ZOO_ALGOS:
        return
    method, learner = algo.rsplit("_", 1)
    try:
        cfg = load_config(conf, env_id, learner)
    except ConfigError as e:
        sys.exit(f"sb3_trustcomm.experiment.zoo: config error: {e}")
    _ENTRY_POLICY_KWARGS[method] = dict(cfg.policy_kwargs)


def main(argv: list[str] | None = None) -> None:
    """``python -m sb3_trustcomm.experiment.zoo [train|enjoy|record_video] <rl_zoo3 arguments>``: register, then run the zoo's
    trainer (default), its ``enjoy`` or its ``record_video`` with our algorithm names available."""
    argv = list(sys.argv[1:] if argv is None else argv)
    command = argv.pop(0) if argv and argv[0] in ("train", "enjoy", "record_video") else "train"
    register()
    if command == "train":
        if "--num-threads" not in argv:  # 1 thread: ~5x faster SB3 on small CPUs (the zoo's default is torch's)
            argv += ["--num-threads", "1"]
        _precheck(argv)
        sys.argv = [f"{sys.argv[0]} train", *argv]
        import rl_zoo3.train

        rl_zoo3.train.train()
    elif command == "enjoy":
        sys.argv = [f"{sys.argv[0]} enjoy", *argv]
        import rl_zoo3.enjoy

        rl_zoo3.enjoy.enjoy()
    else:
        import runpy

        sys.argv = [f"{sys.argv[0]} record_video", *argv]
        runpy.run_module("rl_zoo3.record_video", run_name="__main__", alter_sys=True)


if __name__ == "__main__":
    main()
