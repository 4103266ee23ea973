"""Zoo-style YAML configs: loading, validation, and turning an entry into a model.

File scheme (``zoo_configs/``): one file per *zoo algorithm*, named ``<method>_<learner>.yml``
(``trustcomm_ppo.yml``, ``magic_ppo.yml``, ``ic3net_ppo.yml``, ``nocomm_ppo.yml``, ``trustcomm_a2c.yml``), each keyed by
gymnasium env id exactly as rl-baselines3-zoo expects. In rl-zoo an entry is selected by ``(--algo, --env)`` only, so the
communication method is part of the algorithm name: ``sb3_trustcomm.experiment.zoo`` registers ``trustcomm_ppo``,
``magic_ppo``, ... as aliases of :class:`TrustCommPPO` (and ``*_a2c`` of :class:`TrustCommA2C`). This keeps every file
loadable by the zoo's own trainer, keeps the zoo's log folders (``logs/<algo>/<env>_<n>``) apart per method, and gives
each method its own Optuna sampler.

An entry uses the zoo keys (``n_timesteps``, ``n_envs``, ``policy``, ``policy_kwargs`` as a YAML mapping, ``env_kwargs``,
``callback``, ``monitor_kwargs``); every other key goes to the algorithm constructor (``learning_rate``, ``tom_coef``...).
The attack is configured *inside* the attack callback's kwargs, because the zoo passes any unknown top-level key to the
algorithm constructor::

    callback:
      - sb3_trustcomm.callbacks.AttackCallback:
          start_timestep: 4000
          attack: {name: pgd, epsilon: 0.5, alpha: 0.1, steps: 10, beta: 0.3}

Every problem is reported as :class:`ConfigError` naming the file, the key path and the offending value.

Modules (data flows down the list; this ``__init__`` only re-exports):

* :mod:`~sb3_trustcomm.config.errors`: :class:`ConfigError`;
* :mod:`~sb3_trustcomm.config.checks`: type predicates and per-key value checks;
* :mod:`~sb3_trustcomm.config.registry`: methods, learners, zoo keys; algorithm / policy / attack / env introspection;
* :mod:`~sb3_trustcomm.config.schedules`: :class:`LinearDecay`;
* :mod:`~sb3_trustcomm.config.attack_spec`: :class:`AttackSpec`, :func:`parse_attack_spec`;
* :mod:`~sb3_trustcomm.config.run_config`: :class:`RunConfig`;
* :mod:`~sb3_trustcomm.config.validation`: :func:`validate_entry`;
* :mod:`~sb3_trustcomm.config.loading`: :func:`load_zoo_file`, :func:`load_config`, :func:`validate_file`.
"""

from sb3_trustcomm.config.attack_spec import AttackSpec as AttackSpec
from sb3_trustcomm.config.attack_spec import parse_attack_spec
from sb3_trustcomm.config.checks import ALGO_CHECKS as ALGO_CHECKS
from sb3_trustcomm.config.checks import ATTACK_CHECKS as ATTACK_CHECKS
from sb3_trustcomm.config.checks import POLICY_KWARG_CHECKS as POLICY_KWARG_CHECKS
from sb3_trustcomm.config.errors import ConfigError
from sb3_trustcomm.config.loading import default_config_path, load_config, load_zoo_file, validate_file
from sb3_trustcomm.config.registry import ATTACK_CALLBACK_NAMES, METHODS
from sb3_trustcomm.config.registry import BACKENDS as BACKENDS
from sb3_trustcomm.config.registry import GRAPH_VARIANTS as GRAPH_VARIANTS
from sb3_trustcomm.config.registry import LEARNERS as LEARNERS
from sb3_trustcomm.config.registry import POLICY_TO_METHOD as POLICY_TO_METHOD
from sb3_trustcomm.config.registry import RESERVED_ALGO_KEYS as RESERVED_ALGO_KEYS
from sb3_trustcomm.config.registry import UNSUPPORTED_ZOO_KEYS as UNSUPPORTED_ZOO_KEYS
from sb3_trustcomm.config.registry import ZOO_KEYS as ZOO_KEYS
from sb3_trustcomm.config.registry import _ensure_envs_registered as _ensure_envs_registered
from sb3_trustcomm.config.registry import algo_class as algo_class
from sb3_trustcomm.config.registry import base_method as base_method
from sb3_trustcomm.config.registry import env_default_config as env_default_config
from sb3_trustcomm.config.registry import method_of as method_of
from sb3_trustcomm.config.registry import policy_class as policy_class
from sb3_trustcomm.config.run_config import RunConfig
from sb3_trustcomm.config.schedules import LinearDecay as LinearDecay
from sb3_trustcomm.config.validation import validate_entry

__all__ = [
    "ATTACK_CALLBACK_NAMES",
    "METHODS",
    "ConfigError",
    "RunConfig",
    "default_config_path",
    "load_config",
    "load_zoo_file",
    "parse_attack_spec",
    "validate_entry",
    "validate_file",
]


def __getattr__(name: str) -> type:
    """``LinearSchedule``: the name under which zips saved before the rename pickled :class:`LinearDecay`."""
    if name == "LinearSchedule":
        return LinearDecay
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
