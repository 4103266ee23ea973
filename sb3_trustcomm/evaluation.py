"""Evaluation harness: success / return / collisions under a message attack, and trust-score detection quality.

::

    from sb3_trustcomm.evaluation import evaluate, format_table, save_results

    clean = evaluate(model, "TrustComm/Intersection-v0", attack=None, n_episodes=100, seeds=[0, 1, 2])
    pgd = evaluate(model, "TrustComm/Intersection-v0", attack=("pgd", {"epsilon": 0.2}), n_episodes=100, seeds=[0, 1, 2])
    print(format_table([clean, pgd]))
    save_results("results/eval.json", [clean, pgd])

Protocol (deterministic for a given seed list):

* one single (non-vectorised) env, built once per call; for seed ``s`` (one *block*), episode ``e`` is reset with
  ``env.reset(seed=derive_seed(s, e))``; the attack is reset with ``derive_seed(s, ATTACK_STREAM)`` at the block start
  and ``attack.reset_episode()`` is called at every episode start; with ``deterministic=False`` the global torch RNG
  is seeded with the episode seed (and restored afterwards);
* ``n_episodes`` episodes *per seed*; every metric is computed per block, then reported as mean ± std over the
  blocks (sample std, ``ddof=1``; 0 with a single seed). ``per_seed`` keeps the block values;
* the env gets ``config["attackers"] = n_attackers`` (a count drawn per episode from the env's RNG), also for the
  clean evaluation, so clean and attacked runs play the *same* episodes and the attacker labels exist for the
  detection metrics. Envs that only take attacker indices (the toy ``CommRelayEnv``) get
  :class:`DrawAttackersWrapper` instead. An explicit ``env_kwargs["config"]["attackers"]`` wins over ``n_attackers``;
* the policy's attack is replaced for the duration of the call and restored afterwards (also on error).

Metrics per block:

* ``success_rate``: share of episodes whose last ``info["is_success"]`` is true;
* ``return``: undiscounted sum of the (team) reward; ``episode_length``: steps;
* ``collision_rate``: share of episodes in which any agent had ``info["crashed"]`` true;
* ``attacked_fraction``: ``attack.stats.fraction_attacked`` (steps with an attacker on which the attack acted; PGD's
  ``beta`` rule makes it < 1; so do steps where no one hears the attacker, which ``attacked_fraction_with_victims`` in
  ``per_seed`` leaves out); ``action_flip_rate``: share of victim decisions (receivers of an attacker, on steps with
  an attacker) whose greedy action under the sent messages differs from the clean one (``AttackStats``);
* detection (only for policies exposing per-sender trust ``eta_j``, see :func:`policy_trust_scores`): every step,
  every alive sender that at least one agent hears (``comm_mask``) is one sample with label = true attacker and
  score = ``1 - eta_j``. ``roc_auc`` (Mann-Whitney, ties averaged), and ``precision`` / ``recall`` of the rule
  ``eta_j < eta_trust`` (the policy's blocking rule of eq. 3) for the "attacker" class. Pooled over all blocks.
  In a clean evaluation the labels still mark the would-be attackers, so the AUC is about 0.5 for a sound detector.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from sb3_trustcomm.attacks.base import MessageAttack
from sb3_trustcomm.attacks.registry import AttackSpec, resolve_attack
from sb3_trustcomm.io import atomic_write_json, to_jsonable

__all__ = [
    "ATTACK_STREAM",
    "DetectionResult",
    "DrawAttackersWrapper",
    "EvaluationResult",
    "derive_seed",
    "evaluate",
    "evaluate_many",
    "format_table",
    "get_policy_attack",
    "load_results",
    "make_eval_env",
    "policy_eta_trust",
    "policy_trust_scores",
    "precision_recall",
    "roc_auc",
    "save_results",
]

ATTACK_STREAM = 1_000_003
"""Episode index reserved for the attack's generator seed within a block (never used as an episode)."""

EnvSpec = str | Callable[..., gym.Env]


# ---------------------------------------------------------------------------------------------------- statistics
def roc_auc(labels: np.ndarray, scores: np.ndarray) -> float:
    """ROC AUC of ``scores`` for the positive class ``labels == 1`` (rank statistic, ties get average ranks).

    Equals P(score of a random positive > score of a random negative) + 0.5 P(tie). NaN if a class is empty.

    :param labels: ``(M,)`` 0/1 or bool.
    :param scores: ``(M,)`` floats, higher = more positive.
    """
    y = np.asarray(labels).astype(bool).ravel()
    s = np.asarray(scores, dtype=np.float64).ravel()
    if y.shape != s.shape:
        raise ValueError(f"labels and scores must have the same shape, got {y.shape} and {s.shape}")
    n_pos = int(y.sum())
    n_neg = y.size - n_pos
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    _, inverse, counts = np.unique(s, return_inverse=True, return_counts=True)
    ends = np.cumsum(counts).astype(np.float64)
    average_rank = ends - (counts - 1) / 2.0  # 1-based average rank of each distinct value
    ranks = average_rank[inverse]
    u = ranks[y].sum() - n_pos * (n_pos + 1) / 2.0
    return float(u / (n_pos * n_neg))


def precision_recall(labels: np.ndarray, predicted: np.ndarray) -> tuple[float, float]:
    """Precision and recall of boolean predictions for the positive class (NaN when undefined)."""
    y = np.asarray(labels).astype(bool).ravel()
    p = np.asarray(predicted).astype(bool).ravel()
    tp = int((y & p).sum())
    precision = tp / int(p.sum()) if p.any() else float("nan")
    recall = tp / int(y.sum()) if y.any() else float("nan")
    return precision, recall


def _mean_std(values: Sequence[float]) -> tuple[float, float]:
    v = np.asarray([x for x in values if x is not None and not math.isnan(x)], dtype=np.float64)
    if v.size == 0:
        return float("nan"), float("nan")
    return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0


def derive_seed(seed: int, index: int) -> int:
    """Deterministic 32-bit seed for episode ``index`` of block ``seed`` (``numpy.random.SeedSequence``)."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1, dtype=np.uint32)[0])


# ---------------------------------------------------------------------------------------------------- results
@dataclass
class DetectionResult:
    """Detection quality of trust scores against the true attacker labels (see module docstring)."""

    roc_auc: float
    precision: float
    recall: float
    eta_trust: float | None
    n_samples: int
    n_attacker_samples: int
    unit: str = "sender-step"


@dataclass
class EvaluationResult:
    """One ``evaluate`` call: metrics as mean ± std over the seed blocks. JSON-able via :meth:`to_dict`."""

    label: str
    env_id: str
    attack: dict[str, Any] | None
    n_episodes: int
    seeds: list[int]
    deterministic: bool
    n_attackers: int
    success_rate_mean: float
    success_rate_std: float
    return_mean: float
    return_std: float
    collision_rate_mean: float
    collision_rate_std: float
    episode_length_mean: float
    episode_length_std: float
    attacked_fraction_mean: float | None = None
    attacked_fraction_std: float | None = None
    action_flip_rate_mean: float | None = None
    action_flip_rate_std: float | None = None
    detection: DetectionResult | None = None
    comm_stats: dict[str, float] = field(default_factory=dict)
    per_seed: list[dict[str, Any]] = field(default_factory=list)
    wall_time_s: float = field(default=0.0, compare=False)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (non-finite floats become None in JSON)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EvaluationResult:
        """Inverse of :meth:`to_dict` (JSON ``null`` metrics come back as NaN)."""
        d = dict(data)
        det = d.get("detection")
        if det is not None:
            d["detection"] = DetectionResult(
                **{k: (math.nan if v is None and k != "eta_trust" else v) for k, v in det.items()}
            )
        for key in ("success_rate_mean", "success_rate_std", "return_mean", "return_std", "collision_rate_mean",
                    "collision_rate_std", "episode_length_mean", "episode_length_std"):  # fmt: skip
            if d.get(key) is None:
                d[key] = math.nan
        return cls(**d)


# ---------------------------------------------------------------------------------------------------- env
class DrawAttackersWrapper(gym.Wrapper):
    """Overrides the ``attacker`` observation key with ``n_attackers`` agents drawn at each reset.

    For envs whose own ``attackers`` config takes indices only. The draw uses a generator seeded from the reset seed
    (``numpy.random.default_rng([seed, 0xA77ACC])``), so it is reproducible per episode seed.
    """

    def __init__(self, env: gym.Env, n_attackers: int) -> None:
        super().__init__(env)
        n_agents = int(env.observation_space["attacker"].shape[0])
        if not 0 <= int(n_attackers) <= n_agents:
            raise ValueError(f"n_attackers={n_attackers} must be in [0, n_agents={n_agents}]")
        self.n_attackers = int(n_attackers)
        self.n_agents = n_agents
        self._rng = np.random.default_rng()
        self._label = np.zeros(n_agents, dtype=np.float32)

    def _relabel(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        obs = dict(obs)
        obs["attacker"] = self._label.copy()
        return obs

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self._rng = np.random.default_rng([int(seed), 0xA77ACC])
        self._label = np.zeros(self.n_agents, dtype=np.float32)
        self._label[self._rng.choice(self.n_agents, size=self.n_attackers, replace=False)] = 1.0
        obs, info = self.env.reset(seed=seed, options=options)
        return self._relabel(obs), info

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._relabel(obs), reward, terminated, truncated, info


def make_eval_env(env: EnvSpec, env_kwargs: Mapping[str, Any] | None = None, n_attackers: int = 1) -> gym.Env:
    """Build the evaluation env with ``n_attackers`` drawn per episode.

    :param env: a registered gymnasium id (``gym.make``) or a callable / env class taking ``config=`` and kwargs.
    :param env_kwargs: kwargs for the constructor; its ``"config"`` dict is merged with ``{"attackers": n}``.
    :param n_attackers: attacker count (0: leave the env's attacker setting alone).
    """
    kwargs = dict(env_kwargs or {})
    config = dict(kwargs.pop("config", None) or {})
    build: Callable[..., gym.Env] = (lambda **kw: gym.make(env, **kw)) if isinstance(env, str) else env
    if not n_attackers or "attackers" in config:
        return build(config=config, **kwargs) if config else build(**kwargs)
    try:
        return build(config={**config, "attackers": int(n_attackers)}, **kwargs)
    except (TypeError, ValueError):
        # the env does not take a count (e.g. CommRelayEnv takes indices only): draw the labels in a wrapper
        base = build(config=config, **kwargs) if config else build(**kwargs)
        return DrawAttackersWrapper(base, int(n_attackers))


def _env_name(env: EnvSpec) -> str:
    if isinstance(env, str):
        return env
    return getattr(env, "__name__", type(env).__name__)


# ---------------------------------------------------------------------------------------------------- policy access
def _policy_of(model: Any) -> Any:
    return getattr(model, "policy", model)


def get_policy_attack(policy: Any) -> Any:
    """The attack currently attached to ``policy`` (None if none or unknown)."""
    for name in ("attack", "_attack"):
        value = getattr(policy, name, None)
        if value is not None and callable(getattr(value, "perturb", None)):
            return value
    for module in getattr(policy, "modules", lambda: [])():
        if module is policy:
            continue
        value = module.__dict__.get("_attack")
        if value is not None:
            return value
    return None


def _set_policy_attack(policy: Any, attack: Any) -> None:
    setter = getattr(policy, "set_attack", None)
    if setter is None:
        if attack is None:
            return
        raise TypeError(f"{type(policy).__name__} has no set_attack(...): it cannot be evaluated under a message attack")
    setter(attack)


def policy_eta_trust(policy: Any) -> float | None:
    """The policy's trust threshold ``eta_trust`` (searched on the policy and its sub-modules), or None."""
    value = getattr(policy, "eta_trust", None)
    if isinstance(value, int | float):
        return float(value)
    for module in getattr(policy, "modules", lambda: [])():
        value = getattr(module, "eta_trust", None)
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
    return None


def _as_numpy(x: Any) -> np.ndarray | None:
    if x is None:
        return None
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().float().numpy()
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    return arr if arr.ndim >= 1 else None


def policy_trust_scores(policy: Any, n_agents: int) -> np.ndarray | None:
    """Per-sender trust ``eta_j`` of the policy's last forward, ``(N,)`` (first batch row), or None.

    Looked up, in order: ``policy.last_trust``; ``policy.last_comm["trust"]`` (our ``CommActorCriticPolicy``);
    ``policy.last_output.trust`` (a ``CommOutput``); the same on
    sub-modules; ``policy.last_stats["trust"]`` / ``["trust_per_sender"]`` (arrays); ``last_stats["trust_<j>"]`` /
    ``["trust_sender_<j>"]`` floats. Shapes ``(N,)``, ``(B, N)`` or receiver x sender ``(B, N, N)`` / ``(N, N)``
    (averaged over receivers that are not the sender) are accepted.
    """
    candidates: list[Any] = [getattr(policy, "last_trust", None), (getattr(policy, "last_comm", None) or {}).get("trust")]
    out = getattr(policy, "last_output", None)
    candidates.append(getattr(out, "trust", None))
    for module in getattr(policy, "modules", lambda: [])():
        if module is not policy:
            candidates.append(module.__dict__.get("last_trust"))
            candidates.append(getattr(module.__dict__.get("last_output"), "trust", None))
    stats = getattr(policy, "last_stats", None) or {}
    candidates += [stats.get("trust"), stats.get("trust_per_sender")]
    for prefix in ("trust_sender_", "trust_"):
        keys = [f"{prefix}{j}" for j in range(n_agents)]
        if all(k in stats for k in keys):
            candidates.append([stats[k] for k in keys])
    for cand in candidates:
        arr = _as_numpy(cand)
        if arr is None:
            continue
        if arr.shape == (n_agents,):
            return arr.astype(np.float64)
        if arr.ndim == 2 and arr.shape == (n_agents, n_agents):
            arr = arr[None]
        if arr.ndim == 2 and arr.shape[1] == n_agents:
            return arr[0].astype(np.float64)
        if arr.ndim == 3 and arr.shape[1:] == (n_agents, n_agents):
            m = arr[0].astype(np.float64)
            off = ~np.eye(n_agents, dtype=bool)
            return np.array([m[:, j][off[:, j]].mean() for j in range(n_agents)])
    return None


# ---------------------------------------------------------------------------------------------------- evaluate
def _run_block(
    model: Any,
    policy: Any,
    env: gym.Env,
    seed: int,
    n_episodes: int,
    deterministic: bool,
    attack: MessageAttack | None,
    n_agents: int,
    detect: list[tuple[np.ndarray, np.ndarray]] | None,
) -> dict[str, Any]:
    """``n_episodes`` episodes of one seed block; appends (labels, trust) samples to ``detect``."""
    if attack is not None:
        attack.reset(seed=derive_seed(seed, ATTACK_STREAM))
        attack.recording = True
    successes, returns, lengths, collisions = [], [], [], []
    comm_sums: dict[str, float] = {}
    n_steps = 0
    for ep in range(n_episodes):
        ep_seed = derive_seed(seed, ep)
        if not deterministic:
            torch.manual_seed(ep_seed)
        if attack is not None:
            attack.reset_episode()
        obs, info = env.reset(seed=ep_seed)
        done, ep_return, ep_len, crashed, success = False, 0.0, 0, False, False
        while not done:
            action, _ = model.predict(obs, deterministic=deterministic)
            n_steps += 1
            for key, value in (getattr(policy, "last_stats", None) or {}).items():
                if isinstance(value, (int, float)) and math.isfinite(value):
                    comm_sums[key] = comm_sums.get(key, 0.0) + float(value)
            if detect is not None:
                trust = policy_trust_scores(policy, n_agents)
                if trust is not None:
                    comm = np.asarray(obs["comm_mask"]) > 0.5
                    heard = comm.any(axis=0)  # sender j is heard by someone
                    if heard.any():
                        detect.append((np.asarray(obs["attacker"])[heard] > 0.5, trust[heard]))
            obs, reward, terminated, truncated, info = env.step(action)
            ep_return += float(reward)
            ep_len += 1
            crashed = crashed or bool(np.any(info.get("crashed", False)))
            done = bool(terminated or truncated)
        success = bool(info.get("is_success", False))
        successes.append(success)
        returns.append(ep_return)
        lengths.append(ep_len)
        collisions.append(crashed)
    block: dict[str, Any] = {
        "seed": int(seed),
        "success_rate": float(np.mean(successes)),
        "return": float(np.mean(returns)),
        "collision_rate": float(np.mean(collisions)),
        "episode_length": float(np.mean(lengths)),
        # per-step means of the policy's comm statistics (adjacency_density, trust_mean, blocked_frac, ...)
        "comm_stats": {key: total / max(n_steps, 1) for key, total in sorted(comm_sums.items())},
    }
    if attack is not None:
        stats = attack.stats
        block["attacked_fraction"] = stats.fraction_attacked
        block["attacked_fraction_with_victims"] = stats.fraction_attacked_with_victims
        block["action_flip_rate"] = stats.action_flip_rate
        block["attack_stats"] = stats.as_dict()
    return block


def evaluate(
    model: Any,
    env_id: EnvSpec,
    attack: AttackSpec = None,
    n_episodes: int = 100,
    seeds: Iterable[int] = (0, 1, 2),
    env_kwargs: Mapping[str, Any] | None = None,
    deterministic: bool = True,
    n_attackers: int = 1,
    eta_trust: float | None = None,
    label: str | None = None,
) -> EvaluationResult:
    """Evaluate ``model`` on ``env_id`` (clean if ``attack`` is None) over seed blocks. See the module docstring.

    :param model: an SB3 algorithm (``model.policy``) or a policy; must have ``predict``.
    :param env_id: gymnasium id or env constructor (called with ``config=...`` and ``env_kwargs``).
    :param attack: None, a :class:`MessageAttack`, ``(name, params)``, a name or a ``{"name": ...}`` mapping.
    :param n_episodes: episodes *per seed*.
    :param seeds: one block per seed.
    :param env_kwargs: constructor kwargs (``{"config": {...}}`` for our envs).
    :param deterministic: greedy actions.
    :param n_attackers: attackers drawn per episode (also labelled in clean runs; 0 = env default).
    :param eta_trust: threshold for precision/recall; default: the policy's own ``eta_trust`` (0.5 if it has none).
    :param label: row name in tables (default: the attack name or ``"clean"``).
    :raises ValueError: for ``n_episodes < 1`` or an empty seed list.
    """
    seeds = [int(s) for s in seeds]
    if int(n_episodes) < 1:
        raise ValueError(f"n_episodes must be >= 1, got n_episodes={n_episodes!r}")
    if not seeds:
        raise ValueError("seeds must contain at least one seed, got an empty list")
    attack_obj = resolve_attack(attack)
    policy = _policy_of(model)
    env = make_eval_env(env_id, env_kwargs, n_attackers)
    n_agents = int(env.observation_space["attacker"].shape[0]) if "attacker" in env.observation_space.spaces else 0
    previous = get_policy_attack(policy)
    previous_recording = getattr(attack_obj, "recording", True)
    rng_state = torch.get_rng_state()
    detect: list[tuple[np.ndarray, np.ndarray]] = []
    start = time.perf_counter()
    try:
        _set_policy_attack(policy, attack_obj)
        blocks = [
            _run_block(model, policy, env, s, int(n_episodes), deterministic, attack_obj, n_agents, detect) for s in seeds
        ]
    finally:
        _set_policy_attack(policy, previous)
        if attack_obj is not None:
            attack_obj.recording = previous_recording
        torch.set_rng_state(rng_state)
        env.close()

    def ms(key: str) -> tuple[float, float]:
        return _mean_std([b[key] for b in blocks])

    detection = None
    if detect:
        labels = np.concatenate([d[0] for d in detect])
        trust = np.concatenate([d[1] for d in detect])
        threshold = eta_trust if eta_trust is not None else policy_eta_trust(policy)
        threshold_used = 0.5 if threshold is None else float(threshold)
        precision, recall = precision_recall(labels, trust < threshold_used)
        detection = DetectionResult(
            roc_auc=roc_auc(labels, 1.0 - trust),
            precision=precision,
            recall=recall,
            eta_trust=threshold_used,
            n_samples=int(labels.size),
            n_attacker_samples=int(labels.sum()),
        )
    result = EvaluationResult(
        label=label or (attack_obj.name if attack_obj is not None else "clean"),
        env_id=_env_name(env_id),
        attack=attack_obj.spec() if attack_obj is not None else None,
        n_episodes=int(n_episodes),
        seeds=seeds,
        deterministic=bool(deterministic),
        n_attackers=int(n_attackers),
        success_rate_mean=ms("success_rate")[0],
        success_rate_std=ms("success_rate")[1],
        return_mean=ms("return")[0],
        return_std=ms("return")[1],
        collision_rate_mean=ms("collision_rate")[0],
        collision_rate_std=ms("collision_rate")[1],
        episode_length_mean=ms("episode_length")[0],
        episode_length_std=ms("episode_length")[1],
        detection=detection,
        comm_stats={k: float(np.mean([b["comm_stats"].get(k, math.nan) for b in blocks])) for k in blocks[0]["comm_stats"]},
        per_seed=blocks,
        wall_time_s=time.perf_counter() - start,
    )
    if attack_obj is not None:
        result.attacked_fraction_mean, result.attacked_fraction_std = ms("attacked_fraction")
        result.action_flip_rate_mean, result.action_flip_rate_std = ms("action_flip_rate")
    return result


def evaluate_many(model: Any, env_id: EnvSpec, attacks: Mapping[str, AttackSpec], **kwargs: Any) -> list[EvaluationResult]:
    """:func:`evaluate` once per ``{label: attack}`` entry (same seeds, hence the same episodes)."""
    return [evaluate(model, env_id, attack=spec, label=name, **kwargs) for name, spec in attacks.items()]


# ---------------------------------------------------------------------------------------------------- output
Results = EvaluationResult | Sequence[EvaluationResult] | Mapping[str, EvaluationResult]


def _as_list(results: Results) -> list[EvaluationResult]:
    if isinstance(results, EvaluationResult):
        return [results]
    if isinstance(results, Mapping):
        return list(results.values())
    return list(results)


def save_results(path: str, results: Results) -> str:
    """Write results atomically as strict JSON: ``{"results": [EvaluationResult.to_dict(), ...]}``."""
    payload = {"results": [r.to_dict() for r in _as_list(results)]}
    atomic_write_json(path, to_jsonable(payload))
    return str(path)


def load_results(path: str) -> list[EvaluationResult]:
    """Read a file written by :func:`save_results`."""
    import json

    with open(path, encoding="utf-8") as f:
        data = json.load(f)
    return [EvaluationResult.from_dict(d) for d in data["results"]]


def _fmt(mean: float | None, std: float | None = None, pct: bool = False, digits: int = 2) -> str:
    if mean is None or (isinstance(mean, float) and math.isnan(mean)):
        return "-"
    scale = 100.0 if pct else 1.0
    text = f"{mean * scale:.{1 if pct else digits}f}"
    if std is not None and not (isinstance(std, float) and math.isnan(std)):
        text += f" ± {std * scale:.{1 if pct else digits}f}"
    return text + ("%" if pct else "")


def format_table(results: Results) -> str:
    """Markdown table of results: one row per :class:`EvaluationResult`."""
    header = [
        "run", "env", "success", "return", "collisions", "ep. length", "steps attacked", "action flips",
        "trust AUC", "precision", "recall",
    ]  # fmt: skip
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for r in _as_list(results):
        det = r.detection
        row = [
            r.label,
            r.env_id,
            _fmt(r.success_rate_mean, r.success_rate_std, pct=True),
            _fmt(r.return_mean, r.return_std),
            _fmt(r.collision_rate_mean, r.collision_rate_std, pct=True),
            _fmt(r.episode_length_mean, r.episode_length_std, digits=1),
            _fmt(r.attacked_fraction_mean, pct=True),
            _fmt(r.action_flip_rate_mean, pct=True),
            _fmt(det.roc_auc, digits=3) if det else "-",
            _fmt(det.precision, digits=3) if det else "-",
            _fmt(det.recall, digits=3) if det else "-",
        ]
        lines.append("| " + " | ".join(row) + " |")
    seeds = sorted({len(r.seeds) for r in _as_list(results)})
    lines.append("")
    lines.append(f"mean ± std over seed blocks ({', '.join(map(str, seeds))} seeds); episodes per seed: "
                 f"{', '.join(sorted({str(r.n_episodes) for r in _as_list(results)}))}")  # fmt: skip
    return "\n".join(lines)
