"""AuxLossMixin: what TrustCommPPO and TrustCommA2C share on top of SB3's PPO and A2C.

SB3 builds the actor-critic loss inline in ``train()`` with no hook for extra terms, so (as sb3-contrib does for
MaskablePPO and RecurrentPPO) each algorithm carries a copy of its parent's ``train()`` with the auxiliary terms
added. This mixin holds everything else:

* the coefficients ``tom_coef``, ``trust_coef``, ``recon_coef`` of the policy's auxiliary losses
  (``"tom_kl"``: eq. 4, ``"trust_bce"``: TrustNet's self-supervised detection loss, ``"recon_mse"``: the
  reconstruction loss of eq. 3), validated and stored as plain attributes so ``save``/``load`` keep them;
* :meth:`AuxLossMixin._evaluate_actions`: asks the policy only for the terms whose coefficient is ``> 0``. With all
  coefficients at 0 it calls the policy's plain ``evaluate_actions`` and adds nothing to the loss, so the run is
  bit-identical to vanilla PPO/A2C with the same seed (a ``0 * aux`` term would not be: it changes the graph);
* logging: ``train/aux_<name>`` (unweighted term, mean over minibatches) and, during rollouts, the policy's
  ``last_stats`` as ``comm/<name>`` (e.g. ``comm/trust_mean``, the mean trust of received messages);
* a ``load`` guard: the algorithm's family name is saved with the model and checked on load.

Loading with plain SB3. ``PPO.load(trustcomm_zip)`` succeeds (SB3 cannot be told otherwise) and gives a model
with identical predictions, but a ``PPO`` trains without the auxiliary losses. Load with ``TrustCommPPO.load`` to
continue training. Likewise ``PPO(TrustCommPolicy, env)`` runs, as the no-auxiliary-loss ablation.
"""

from __future__ import annotations

import math
import threading
import warnings
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback, ConvertCallback
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.type_aliases import MaybeCallback

from sb3_trustcomm.comm.stats import StatsPool
from sb3_trustcomm.envs.spaces import BINARY_OBS_KEYS

__all__ = ["AUX_COEFS", "BINARY_OBS_KEYS", "AuxLossMixin", "CommMetricsCallback", "check_schedule", "check_vec_normalize"]

AUX_COEFS: dict[str, str] = {"tom_kl": "tom_coef", "trust_bce": "trust_coef", "recon_mse": "recon_coef"}
"""Auxiliary-loss name (as returned by the policy, :data:`~sb3_trustcomm.policies.networks.AUX_TERMS`) -> coefficient
attribute of the algorithm."""


_LOADING = threading.local()  # inside AuxLossMixin.load (schedules are not re-checked there)

SAFE_VEC_NORMALIZE = 'VecNormalize(venv, norm_obs_keys=["obs"])'


def check_schedule(name: str, value: Any, allow_none: bool = False) -> None:
    """Raise ``ValueError`` naming ``name`` unless ``value`` is a finite float > 0 or a schedule starting (progress 1)
    at a finite value > 0 and finite at progress 0.5 and 0 (a ``learning_rate`` of 0 would silently never learn)."""
    if value is None and allow_none:
        return
    if callable(value):
        try:
            values = [float(value(p)) for p in (1.0, 0.5, 0.0)]
        except Exception as exc:
            raise ValueError(f"{name}={value!r}: the schedule cannot be evaluated ({type(exc).__name__}: {exc})") from None
        if not all(math.isfinite(v) for v in values) or values[0] <= 0 or min(values) < 0:
            raise ValueError(
                f"{name}={value!r}: a schedule must start > 0 and stay finite and >= 0, got {values} at progress 1, .5, 0"
            )
        return
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{name}={value!r}: expected a float > 0 or a schedule callable")
    if not (math.isfinite(float(value)) and float(value) > 0):
        raise ValueError(f"{name}={value!r}: expected a finite float > 0")


def check_vec_normalize(env: Any) -> None:
    """Raise ``ValueError`` if ``env`` is wrapped in a VecNormalize that normalises a 0/1 key (mask or label).

    SB3's default normalises every Dict key: ``attacker`` stops being 0/1 (the attack silently switches off) and the
    thresholded ``comm_mask`` collapses. The safe form normalises only the continuous observation.
    """
    if env is None:
        return
    from stable_baselines3.common.vec_env import unwrap_vec_normalize

    vec_normalize = unwrap_vec_normalize(env)
    if vec_normalize is None or not vec_normalize.norm_obs:
        return
    keys = vec_normalize.norm_obs_keys or []
    bad = [k for k in keys if k in BINARY_OBS_KEYS]
    if bad:
        raise ValueError(
            f"VecNormalize normalises the 0/1 observation key(s) {bad} (norm_obs_keys={list(keys)}): the attacker labels "
            f"and comm masks would stop being 0/1, switching the attack off and collapsing communication. "
            f"Use {SAFE_VEC_NORMALIZE} (or norm_obs=False)"
        )


class CommMetricsCallback(BaseCallback):
    """Log the policy's comm statistics (``policy.last_stats``, detached floats from each forward) as ``<prefix>/<key>``.

    Reads ``last_stats`` after every env step (i.e. the rollout forward, not ``train()``'s) into a
    :class:`~sb3_trustcomm.comm.stats.StatsPool` and records its pooled values, so a logged ratio is the ratio of the
    sums over the logging window (``comm/adjacency_density`` = scheduled pairs / in-range pairs since the last dump),
    the definition the evaluation uses too. A new window starts after each logger dump. Non-scalar and non-finite
    entries are skipped. TrustCommPPO / TrustCommA2C add one with the defaults unless the user passed one; give it to
    plain SB3 algorithms yourself.

    :param prefix: logger key prefix.
    :param keys: only these keys (default: all scalar keys).
    """

    def __init__(self, prefix: str = "comm", keys: Sequence[str] | None = None, verbose: int = 0) -> None:
        super().__init__(verbose=verbose)
        self.prefix = prefix
        self.keys = None if keys is None else list(keys)
        self._pool = StatsPool()
        self._recorded: list[str] = []

    def _on_step(self) -> bool:
        stats = getattr(self.model.policy, "last_stats", None) or {}
        if self._recorded and not any(name in self.logger.name_to_value for name in self._recorded):
            self._pool = StatsPool()  # the logger dumped (and cleared) what we recorded: a new window
        self._pool.add(stats)
        self._recorded = []
        for key, value in self._pool.means().items():
            if (self.keys is not None and key not in self.keys) or not math.isfinite(value):
                continue
            name = f"{self.prefix}/{key}"
            self.logger.record(name, value)
            self._recorded.append(name)
        return True


def _flatten(callbacks: list[BaseCallback]) -> list[BaseCallback]:
    """The callbacks, with SB3's ``CallbackList`` / ``EveryNTimesteps``-style containers opened."""
    out: list[BaseCallback] = []
    for cb in callbacks:
        out.append(cb)
        out += _flatten(list(getattr(cb, "callbacks", []) or []))
        if getattr(cb, "callback", None) is not None:
            out += _flatten([cb.callback])
    return out


class AuxLossMixin:
    """Mixin for on-policy algorithms whose policy exposes auxiliary losses.

    Use as ``class TrustCommPPO(AuxLossMixin, PPO)``; call :meth:`_init_aux` before ``super().__init__()``.
    The policy must implement ``evaluate_actions_with_aux(obs, actions, aux_terms: set[str]) ->
    (values, log_prob, entropy, aux: dict[str, Tensor])`` whenever a coefficient is ``> 0``.
    """

    algorithm_family: ClassVar[str] = ""
    """Name saved with the model (``trustcomm_algorithm``) and checked by ``load``; set by each algorithm."""

    tom_coef: float
    trust_coef: float
    recon_coef: float
    trustcomm_algorithm: str

    def _init_aux(self, tom_coef: float, trust_coef: float, recon_coef: float) -> None:
        """Validate and store the coefficients (floats ``>= 0``)."""
        for attr, value in (("tom_coef", tom_coef), ("trust_coef", trust_coef), ("recon_coef", recon_coef)):
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise TypeError(f"{attr} must be a float >= 0, got {value!r} of type {type(value).__name__}")
            if not (math.isfinite(float(value)) and float(value) >= 0.0):
                raise ValueError(f"{attr} must be a finite float >= 0, got {value!r}")
            setattr(self, attr, float(value))
        self.trustcomm_algorithm = self.algorithm_family

    @property
    def aux_coefs(self) -> dict[str, float]:
        """Coefficient of every auxiliary term, keyed by the term's name."""
        return {name: float(getattr(self, attr)) for name, attr in AUX_COEFS.items()}

    @property
    def active_aux_terms(self) -> frozenset[str]:
        """Names of the auxiliary terms whose coefficient is ``> 0`` (the only ones the policy is asked for)."""
        return frozenset(name for name, coef in self.aux_coefs.items() if coef > 0.0)

    def _check_policy_supports_aux(self) -> None:
        """Raise early (at model creation) if a coefficient is ``> 0`` and the policy cannot provide the terms."""
        active = self.active_aux_terms
        policy = self.policy  # type: ignore[attr-defined]
        if active and not callable(getattr(policy, "evaluate_actions_with_aux", None)):
            coefs = ", ".join(f"{AUX_COEFS[name]}={self.aux_coefs[name]}" for name in sorted(active))
            raise TypeError(
                f"{type(self).__name__} got {coefs} but the policy {type(policy).__name__} has no "
                "evaluate_actions_with_aux(obs, actions, aux_terms); use a CommActorCriticPolicy "
                "(TrustCommPolicy, MagicPolicy, IC3NetPolicy, NoCommPolicy) or set tom_coef=trust_coef=recon_coef=0"
            )

    def _check_setup(self) -> None:
        """Checks run by ``_setup_model`` (creation and load): policy vs coefficients, schedules, VecNormalize."""
        self._check_policy_supports_aux()
        check_vec_normalize(getattr(self, "env", None))
        if hasattr(self.policy, "aux_trainer"):  # type: ignore[attr-defined]
            self.policy.aux_trainer = True  # type: ignore[attr-defined]

    def default_tb_log_name(self) -> str:
        """``<method>_<learner>_<Env-id>`` (e.g. ``magic_ppo_TrustComm-Intersection-v0``): TensorBoard run names that
        tell methods and scenarios apart (SB3's default, the class name, is the same for every method)."""
        # the method from the policy class name (TrustCommPolicy -> trustcomm, MagicPolicy -> magic, ...), which is how
        # config.METHODS names them; no import of sb3_trustcomm.config here (it imports the algorithms)
        method = type(self.policy).__name__.removesuffix("Policy").lower()  # type: ignore[attr-defined]
        learner = self.algorithm_family.replace("TrustComm", "").lower() or type(self).__name__
        name = f"{method}_{learner}"
        try:
            spec = self.env.get_attr("spec", [0])[0]  # type: ignore[attr-defined]
            if spec is not None:
                name += "_" + str(spec.id).replace("/", "-")
        except Exception:  # an env without a spec (a bare class instance)
            pass
        return name

    def _check_schedules(self) -> None:
        """``learning_rate`` / ``clip_range`` / ``clip_range_vf``: finite and > 0 (or a schedule starting so).

        Not on ``load``: a saved model was checked when it was built, and replay tools (rl-zoo's ``enjoy``) load with
        ``custom_objects={"learning_rate": 0.0, ...}`` on purpose."""
        if getattr(_LOADING, "depth", 0):
            return
        for attr in ("learning_rate", "clip_range", "clip_range_vf"):
            if hasattr(self, attr):
                check_schedule(attr, getattr(self, attr), allow_none=attr == "clip_range_vf")

    def set_env(self, env: Any, force_reset: bool = True) -> None:
        """SB3's ``set_env``, refusing a VecNormalize that normalises the mask / label keys."""
        super().set_env(env, force_reset=force_reset)  # type: ignore[misc]
        check_vec_normalize(self.env)  # type: ignore[attr-defined]

    def _requested_aux_terms(self) -> frozenset[str]:
        """Active terms the policy can provide: all active ones, restricted to ``policy.supported_aux_terms`` when
        the policy declares it (MAGIC has no ToM: its ``tom_coef`` is then a no-op, by design of the baseline)."""
        active = self.active_aux_terms
        supported = getattr(self.policy, "supported_aux_terms", None)  # type: ignore[attr-defined]
        return active if supported is None else active & frozenset(supported)

    def _evaluate_actions(
        self, observations: Any, actions: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor | None, th.Tensor | None, dict[str, float]]:
        """Evaluate actions and the requested auxiliary losses in one forward pass.

        :return: ``values (B, 1)``, ``log_prob (B,)``, ``entropy (B,)`` or None, the weighted auxiliary loss
            (None when no term is requested or returned: then nothing is added to the loss) and the unweighted
            values of the returned terms (for logging)
        """
        policy = self.policy  # type: ignore[attr-defined]
        requested = self._requested_aux_terms()
        if not requested:
            values, log_prob, entropy = policy.evaluate_actions(observations, actions)
            return values, log_prob, entropy, None, {}
        values, log_prob, entropy, aux = policy.evaluate_actions_with_aux(observations, actions, set(requested))
        unknown = set(aux) - set(AUX_COEFS)
        if unknown:
            raise KeyError(f"policy returned unknown auxiliary term(s) {sorted(unknown)}; known: {sorted(AUX_COEFS)}")
        missing = requested - set(aux)
        if missing and not getattr(self, "_warned_missing_aux", False):
            # the policy does not declare supported_aux_terms and silently skipped a requested term
            warnings.warn(
                f"{type(policy).__name__} did not return auxiliary term(s) {sorted(missing)}; their "
                f"coefficients ({', '.join(AUX_COEFS[m] for m in sorted(missing))}) have no effect",
                stacklevel=2,
            )
            self._warned_missing_aux = True
        aux_loss: th.Tensor | None = None
        for name in sorted(requested & set(aux)):
            term = self.aux_coefs[name] * aux[name]
            aux_loss = term if aux_loss is None else aux_loss + term
        return values, log_prob, entropy, aux_loss, {name: float(value.detach()) for name, value in aux.items()}

    def _record_aux(self, aux_logs: dict[str, list[float]]) -> None:
        """Log the mean of every auxiliary term over the minibatches as ``train/aux_<name>``."""
        for name, values in aux_logs.items():
            if values:
                self.logger.record(f"train/aux_{name}", float(np.mean(values)))  # type: ignore[attr-defined]

    def _init_callback(self, callback: MaybeCallback, progress_bar: bool = False) -> BaseCallback:
        """Append a :class:`CommMetricsCallback` to the user's callback(s) unless they hold one (each key is then
        logged once per step)."""
        if callback is None:
            callbacks: list[BaseCallback] = []
        elif isinstance(callback, list):
            callbacks = list(callback)
        elif isinstance(callback, BaseCallback):
            callbacks = [callback]
        else:
            callbacks = [ConvertCallback(callback)]
        if not any(isinstance(cb, CommMetricsCallback) for cb in _flatten(callbacks)):
            callbacks.append(CommMetricsCallback())
        return super()._init_callback(callbacks, progress_bar)  # type: ignore[misc]

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_warned_missing_aux"]  # type: ignore[misc]

    @classmethod
    def _check_saved_algorithm(cls, path: Any, custom_objects: dict[str, Any] | None) -> None:
        """Raise if ``path`` was not saved by an algorithm of this family (e.g. a plain PPO or a TrustCommA2C)."""
        position = path.tell() if hasattr(path, "tell") else None
        try:
            data, _, _ = load_from_zip_file(path, load_data=True, custom_objects=custom_objects, device="cpu")
        finally:
            if position is not None:
                path.seek(position)
        saved = (data or {}).get("trustcomm_algorithm")
        if saved != cls.algorithm_family:
            what = f"by {saved}" if saved else "by a plain SB3 algorithm (no trustcomm_algorithm entry)"
            raise ValueError(
                f"{path!r} was saved {what}, not by {cls.algorithm_family}; load it with "
                f"{saved + '.load' if saved else 'the SB3 class that saved it (e.g. PPO.load)'}"
            )

    @classmethod
    def load(cls, path: Any, env: Any = None, device: th.device | str = "auto", **kwargs: Any) -> Any:
        """Load a model saved by this algorithm family (checked); otherwise SB3's ``load``.

        Raises ``ValueError`` if the zip was saved by another algorithm (e.g. plain PPO, or TrustCommA2C into
        TrustCommPPO), because the auxiliary losses and their coefficients would silently be wrong.
        """
        cls._check_saved_algorithm(path, kwargs.get("custom_objects"))
        _LOADING.depth = getattr(_LOADING, "depth", 0) + 1
        try:
            return super().load(path, env=env, device=device, **kwargs)  # type: ignore[misc]
        finally:
            _LOADING.depth -= 1
