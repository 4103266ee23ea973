"""rl-baselines3-zoo integration: register our algorithms in the zoo, then run the zoo's own trainer.

``python -m rl_zoo3.train`` has frozen ``--algo`` choices and cannot register third-party algorithms via
``--gym-packages``; the zoo's documented way (its SBX guide) is a wrapper that adds entries to ``rl_zoo3.utils.ALGOS``
(one dict object shared by ``train.py`` and ``exp_manager.py``) before calling ``rl_zoo3.train.train()``::

    python -m sb3_trustcomm.zoo --algo trustcomm_ppo --env TrustComm/CommRelay-v0 -conf zoo_configs/trustcomm_ppo.yml -n 300
    python -m sb3_trustcomm.zoo --algo magic_ppo --env TrustComm/Intersection-v0 -conf zoo_configs/magic_ppo.yml \\
        -optimize --n-trials 10 --storage logs/study.log --study-name magic

Zoo algorithm names are ``<method>_<learner>`` (``trustcomm_ppo``, ``magic_ppo``, ``ic3net_ppo``, ``nocomm_ppo``
and the ``*_a2c`` variants), all aliases of :class:`TrustCommPPO` / :class:`TrustCommA2C`: the method is carried by the
config's ``policy`` key, and the name keeps log folders and Optuna samplers apart per method.

For ``-optimize`` we also register samplers. rl-zoo merges a sampler's output into the YAML hyper-parameters with a
*shallow* ``dict.update``, so a sampler that returns ``policy_kwargs`` must return the complete mapping: ours take the
zoo's PPO/A2C sampler, drop its ``net_arch`` / ``activation_fn`` (our networks are not MLP-shaped), and return
``policy_kwargs = {**METHOD_POLICY_KWARGS[method], eta_trust: <sampled>}``. rl-zoo's objective is the mean eval reward,
unseeded; ``trustcomm tune`` is the package's own study with a success-under-attack objective.
"""

from __future__ import annotations

import sys
from typing import Any

from sb3_trustcomm.config import METHODS

__all__ = ["METHOD_POLICY_KWARGS", "ZOO_ALGOS", "main", "register"]

#: static policy kwargs re-added by the samplers (rl-zoo's shallow merge would drop the YAML's)
METHOD_POLICY_KWARGS: dict[str, dict[str, Any]] = {
    "trustcomm": {"msg_dim": 16},
    "magic": {"msg_dim": 16},
    "ic3net": {"msg_dim": 16},
    "nocomm": {},
    "ame": {"msg_dim": 16},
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


def _make_sampler(method: str, learner: str):
    def sampler(trial: Any, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
        from rl_zoo3 import hyperparams_opt as hpo

        base = (hpo.sample_ppo_params if learner == "ppo" else hpo.sample_a2c_params)(
            trial, n_actions, n_envs, additional_args
        )
        base.pop("policy_kwargs", None)
        policy_kwargs = dict(METHOD_POLICY_KWARGS[method])
        if method == "trustcomm":
            policy_kwargs["eta_trust"] = trial.suggest_float("eta_trust", 0.05, 0.95)
            base["tom_coef"] = trial.suggest_float("tom_coef", 0.01, 1.0, log=True)
            base["trust_coef"] = trial.suggest_float("trust_coef", 0.01, 1.0, log=True)
        base["policy_kwargs"] = policy_kwargs
        return base

    sampler.__name__ = f"sample_{method}_{learner}_params"
    return sampler


def _make_converter(method: str, learner: str):
    def converter(params: dict[str, Any]) -> dict[str, Any]:
        from rl_zoo3 import hyperparams_opt as hpo

        params = dict(params)
        extra = {k: params.pop(k) for k in ("eta_trust", "tom_coef", "trust_coef") if k in params}
        params.setdefault("net_arch", "small")
        params.setdefault("activation_fn", "tanh")
        out = hpo.convert_onpolicy_params(params)
        out.pop("policy_kwargs", None)
        policy_kwargs = dict(METHOD_POLICY_KWARGS[method])
        if "eta_trust" in extra:
            policy_kwargs["eta_trust"] = extra.pop("eta_trust")
        out.update(extra)
        out["policy_kwargs"] = policy_kwargs
        return out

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


def main(argv: list[str] | None = None) -> None:
    """``python -m sb3_trustcomm.zoo <rl_zoo3.train arguments>``: register, then run the zoo's trainer."""
    if argv is not None:
        sys.argv = [sys.argv[0], *argv]
    if "--num-threads" not in sys.argv:  # 1 thread: ~5x faster SB3 on small CPUs (the zoo's default is torch's)
        sys.argv += ["--num-threads", "1"]
    register()
    import rl_zoo3.train

    rl_zoo3.train.train()


if __name__ == "__main__":
    main()
