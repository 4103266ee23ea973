"""The campaign spec (``experiments/paper/campaign.yml``): what the grid is, validated before any training starts.

A spec names scenarios (gymnasium env ids), methods (:data:`sb3_trustcomm.config.METHODS`), training seeds, and the
stages every cell runs. One *cell* is ``(scenario, method, seed)``; its stages run in this order, each resumable:

``pretrain``
    clean training (the method config's attack callback removed) until the deterministic test success reaches
    ``ceiling - margin`` (the scenario's planner ceiling) or the step budget ``pretrain.budget``, whichever first;
    ``pretrain.keep: best`` keeps the model of the best pretraining evaluation instead of the last one (default
    ``last``): budget-stopped policies swing between updates (an 8-agent MAGIC at 50 % on the evaluation seeds at 9.8e5
    steps scored 18 % at 1e6);
``zero_shot``
    evaluation of the pretrained model, clean and under every attack of ``evaluation.attacks``, for every attacker
    count of the scenario (Table I: 1; Table II: 1-5);
``retrain``
    the paper's adversarial re-training (Fig. 5): from the pretrained weights, ``retrain.n_timesteps`` steps with
    ``retrain.attack`` switched on at ``retrain.attack_start``;
``retrain_eval``
    the re-trained model evaluated like ``zero_shot``.

With ``retrain.init_from: checkpoints`` a scenario may leave ``pretrain`` out: ``zero_shot`` then evaluates, and
``retrain`` starts from, the shipped checkpoint of the same cell, ``<init_from>/<cell slug>/pretrain/model.zip``,
verified against ``<init_from>/manifest.json`` before anything runs (Table II or Fig. 5 from the shipped models).

With ``pretrain.init_from: <path template>`` pretraining is a warm-started second stage: each cell starts from the
weights (and optimizer state) of the model the template names, formatted with ``{scenario}`` (``Intersection-v1``),
``{env_slug}`` (``TrustComm-Intersection-v1``), ``{method}`` and ``{seed}``; for example
``experiments/operating_point/eval/{scenario}.{method}.s{seed}.model.zip`` fine-tunes the evaluated first-stage
models with the ``operating_point_anneal`` recipe. Every cell's file is checked before the first cell runs; a resumed
cell continues from its own checkpoint.

Env ids, zoo entries and attack names are checked by :func:`check_spec` (``campaign run`` calls it before the first
cell; ``load_spec`` checks the rest). An unknown method, scenario or attack is a :class:`ConfigError` naming it.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from sb3_trustcomm.config import ATTACK_CALLBACK_NAMES, METHODS, AttackSpec, ConfigError, parse_attack_spec
from sb3_trustcomm.config.loading import resolve_shipped

__all__ = ["STAGES", "CampaignSpec", "Cell", "ScenarioSpec", "check_spec", "load_spec"]

STAGES = ("pretrain", "zero_shot", "retrain", "retrain_eval")
_ENV_ID = re.compile(r"^[A-Za-z0-9_]+/[A-Za-z0-9_]+-v\d+$")


@dataclass(frozen=True)
class Cell:
    """One grid cell: ``(scenario env id, method, training seed)``; ``key`` is its Optuna grid value."""

    env_id: str
    method: str
    seed: int

    @property
    def key(self) -> str:
        return f"{self.env_id}|{self.method}|{self.seed}"

    @property
    def slug(self) -> str:
        """Folder below the campaign's ``out``: ``<env-slug>/<method>/s<seed>``."""
        return f"{self.env_id.replace('/', '-')}/{self.method}/s{self.seed}"

    @classmethod
    def from_key(cls, key: str) -> Cell:
        env_id, method, seed = key.split("|")
        return cls(env_id, method, int(seed))


@dataclass(frozen=True)
class ScenarioSpec:
    """One scenario row of the spec."""

    env_id: str
    ceiling: float | None = None  # planner ceiling (success rate in [0, 1]); None = train the whole budget
    methods: tuple[str, ...] | None = None  # None = every method of the spec
    attackers: tuple[int, ...] = (1,)  # attacker counts evaluated (Table II: 1..5)
    stages: tuple[str, ...] = STAGES


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign spec. Paths are as written in the file (relative to the working directory)."""

    name: str
    out: str
    scenarios: tuple[ScenarioSpec, ...]
    methods: dict[str, str]  # method -> zoo config file
    seeds: tuple[int, ...]
    learner: str = "ppo"
    storage: str | None = None
    hyperparams: dict[str, Any] = field(default_factory=dict)  # merged into every zoo entry (e.g. the large-batch set)
    pretrain: dict[str, Any] = field(default_factory=dict)
    evaluation: dict[str, Any] = field(default_factory=dict)
    retrain: dict[str, Any] = field(default_factory=dict)
    checkpoint_freq: int = 20_000
    max_retry: int = 3
    claim_grace_s: float = 30.0
    threads: int = 1
    source: str = "<spec>"

    # ------------------------------------------------------------------------------------------------------ grid
    def cells(self) -> list[Cell]:
        """Every cell, in spec order (scenario, method, seed)."""
        out = []
        for sc in self.scenarios:
            for method in sc.methods or tuple(self.methods):
                out.extend(Cell(sc.env_id, method, s) for s in self.seeds)
        return out

    def scenario(self, env_id: str) -> ScenarioSpec:
        return next(sc for sc in self.scenarios if sc.env_id == env_id)

    def cell_dir(self, cell: Cell) -> Path:
        return Path(self.out) / cell.slug

    def storage_url(self) -> str:
        return self.storage or str(Path(self.out) / "campaign.db")

    @property
    def attacks(self) -> list[AttackSpec]:
        return [parse_attack_spec(a, self.source, "evaluation.attacks") for a in self.evaluation["attacks"]]

    @property
    def retrain_attack(self) -> AttackSpec:
        return parse_attack_spec(self.retrain["attack"], self.source, "retrain.attack")

    def expected_steps(self, cell: Cell) -> int:
        """Upper bound on a cell's training steps (pretraining may stop earlier at the ceiling)."""
        stages = self.scenario(cell.env_id).stages
        return int(self.pretrain["budget"]) * ("pretrain" in stages) + int(self.retrain["n_timesteps"]) * ("retrain" in stages)

    # ---------------------------------------------------------------------------------------------- zoo entries
    def entry(self, cell: Cell, stage: str) -> dict[str, Any]:
        """The zoo entry a training stage uses: the method's entry for the env, ``hyperparams`` merged in, the attack
        callback removed (``pretrain``) or replaced by the spec's (``retrain``)."""
        from sb3_trustcomm.config import load_zoo_file

        path = self.methods[cell.method]
        data = load_zoo_file(path)
        if cell.env_id not in data and "default" not in data:
            close = difflib.get_close_matches(cell.env_id, [str(k) for k in data], n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(path, cell.env_id, cell.env_id, f"no entry for this scenario in {cell.method}'s config{hint}")
        entry = copy.deepcopy(dict(data.get(cell.env_id, data.get("default"))))
        for key, value in self.hyperparams.items():
            if isinstance(value, Mapping) and isinstance(entry.get(key), Mapping):
                entry[key] = {**entry[key], **copy.deepcopy(dict(value))}
            else:
                entry[key] = copy.deepcopy(value)
        callbacks = [cb for cb in entry.get("callback") or [] if not _is_attack_callback(cb)]
        if stage == "pretrain":
            entry["n_timesteps"] = float(self.pretrain["budget"])
        else:
            entry["n_timesteps"] = float(self.retrain["n_timesteps"])
            callbacks.append(
                {
                    "sb3_trustcomm.callbacks.AttackCallback": {
                        "start_timestep": int(self.retrain["attack_start"]),
                        "attack": self.retrain_attack.to_dict(),
                    }
                }
            )
        if callbacks:
            entry["callback"] = callbacks
        else:
            entry.pop("callback", None)
        return entry

    def pretrain_init(self, cell: Cell) -> Path | None:
        """The model a cell's pretraining starts from (``pretrain.init_from`` formatted for it), or None (from scratch)."""
        template = self.pretrain.get("init_from")
        if template is None:
            return None
        fields = {"scenario": cell.env_id.split("/", 1)[1], "env_slug": cell.env_id.replace("/", "-")}
        return Path(template.format(**fields, method=cell.method, seed=cell.seed))

    def init_model(self, cell: Cell) -> Path:
        """The pretrained weights of a cell (what ``zero_shot`` evaluates and ``retrain`` starts from): its own
        ``pretrain/model.zip``, or, for a scenario without ``pretrain``, the shipped checkpoint of the same cell under
        ``retrain.init_from``."""
        if "pretrain" in self.scenario(cell.env_id).stages:
            return self.cell_dir(cell) / "pretrain" / "model.zip"
        return Path(self.retrain["init_from"]) / cell.slug / "pretrain" / "model.zip"

    def run_config(self, cell: Cell, stage: str):
        """The validated :class:`~sb3_trustcomm.config.RunConfig` of a training stage."""
        from sb3_trustcomm.config import validate_entry

        try:
            cfg = validate_entry(self.entry(cell, stage), cell.env_id, self.methods[cell.method], self.learner)
        except ConfigError as e:  # a bad value the spec's hyperparams put there: name the spec, not the zoo file
            top = (e.key or "").split(".")[1] if (e.key or "").count(".") else None
            if top is not None and top in self.hyperparams and e.value == self.hyperparams[top]:
                raise ConfigError(self.source, f"hyperparams.{top}", e.value, e.reason) from e
            raise
        if cfg.method != cell.method:
            raise ConfigError(
                self.methods[cell.method],
                f"{cell.env_id}.policy",
                cfg.policy,
                f"with its policy_kwargs.graph this is method {cfg.method!r}, not {cell.method!r}: key the spec by it",
            )
        return cfg


def _is_attack_callback(cb: Any) -> bool:
    name = next(iter(cb)) if isinstance(cb, Mapping) and cb else cb
    return name in ATTACK_CALLBACK_NAMES


# ---------------------------------------------------------------------------------------------------------- loading
_TOP = {f.name for f in dataclasses.fields(CampaignSpec)} - {"source"}
_PRETRAIN = {
    "budget": None,
    "margin": 0.03,
    "eval_freq": 20_000,
    "eval_episodes": 50,
    "eval_seeds": [1000],
    "keep": "last",
    "init_from": None,
}
_INIT_FIELDS = {"scenario", "env_slug", "method", "seed"}
_EVAL = {"n_episodes": 100, "seeds": [0], "attacks": ["pgd"], "n_envs": 1}
_RETRAIN = {"n_timesteps": 200_000, "attack_start": 4000, "attack": "pgd", "init_from": None}
_SCENARIO = {f.name for f in dataclasses.fields(ScenarioSpec)}


def _unknown(source: str, where: str, data: Mapping[str, Any], known: set[str]) -> None:
    for k, v in data.items():
        if k not in known:
            close = difflib.get_close_matches(str(k), sorted(known), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(source, f"{where}{k}", v, f"unknown key{hint}; known: {sorted(known)}")


def _int(source: str, key: str, v: Any, low: int = 0) -> int:
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    if not isinstance(v, int) or isinstance(v, bool) or v < low:
        raise ConfigError(source, key, v, f"expected an integer >= {low}")
    return v


def _ints(source: str, key: str, v: Any, low: int = 0) -> tuple[int, ...]:
    if not isinstance(v, Sequence) or isinstance(v, str) or not v:
        raise ConfigError(source, key, v, "expected a non-empty list of integers")
    out = tuple(_int(source, f"{key}[{i}]", x, low) for i, x in enumerate(v))
    if len(set(out)) != len(out):
        raise ConfigError(source, key, v, "has duplicates")
    return out


def _block(source: str, data: Mapping[str, Any], key: str, defaults: dict[str, Any]) -> dict[str, Any]:
    raw = data.get(key) or {}
    if not isinstance(raw, Mapping):
        raise ConfigError(source, key, raw, "expected a mapping")
    _unknown(source, f"{key}.", raw, set(defaults))
    return {**defaults, **raw}


def _load_methods(source: str, data: Mapping[str, Any]) -> dict[str, str]:
    methods = data["methods"]
    if not isinstance(methods, Mapping) or not methods:
        raise ConfigError(source, "methods", methods, "expected a mapping {method: {config: zoo yml}}")
    out: dict[str, str] = {}
    for m, mspec in methods.items():
        if m not in METHODS:
            close = difflib.get_close_matches(str(m), sorted(METHODS), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(source, f"methods.{m}", m, f"unknown method; known: {sorted(METHODS)}{hint}")
        mspec = mspec or {}
        if not isinstance(mspec, Mapping):
            raise ConfigError(source, f"methods.{m}", mspec, "expected a mapping with 'config'")
        _unknown(source, f"methods.{m}.", mspec, {"config"})
        out[m] = resolve_shipped(str(mspec.get("config") or f"zoo_configs/{m}_{data.get('learner', 'ppo')}.yml"))
        if not os.path.isfile(out[m]):
            raise ConfigError(source, f"methods.{m}.config", out[m], "no such zoo config file")
    return out


def _load_scenario(source: str, env_id: Any, sc: Any, methods: Mapping[str, str]) -> ScenarioSpec:
    where = f"scenarios.{env_id}"
    if not isinstance(env_id, str) or not _ENV_ID.match(env_id):
        raise ConfigError(source, where, env_id, "expected a gymnasium env id like 'TrustComm/Highway-v1'")
    sc = dict(sc or {})
    _unknown(source, f"{where}.", sc, _SCENARIO - {"env_id"})
    ceiling = sc.get("ceiling")
    bad = isinstance(ceiling, bool) or not isinstance(ceiling, (int, float)) or not 0 < ceiling <= 1
    if ceiling is not None and bad:
        raise ConfigError(source, f"{where}.ceiling", ceiling, "expected the planner's success rate in (0, 1]")
    sc_methods = sc.get("methods")
    for m in sc_methods or ():
        if m not in methods:
            raise ConfigError(source, f"{where}.methods", m, f"not among the spec's methods {sorted(methods)}")
    stages = tuple(sc.get("stages", STAGES))
    for st in stages:
        if st not in STAGES:
            raise ConfigError(source, f"{where}.stages", st, f"unknown stage; known: {list(STAGES)}")
    if list(stages) != [s for s in STAGES if s in stages] or not stages:
        raise ConfigError(source, f"{where}.stages", list(stages), f"must keep the order {STAGES}")
    if "retrain_eval" in stages and "retrain" not in stages:
        raise ConfigError(source, f"{where}.stages", list(stages), "retrain_eval needs retrain")
    attackers = _ints(source, f"{where}.attackers", sc.get("attackers", [1]), low=1)
    return ScenarioSpec(
        env_id, None if ceiling is None else float(ceiling), tuple(sc_methods) if sc_methods else None, attackers, stages
    )


def _load_stage_blocks(source: str, data: Mapping[str, Any]) -> tuple[dict, dict, dict]:
    pretrain = _block(source, data, "pretrain", _PRETRAIN)
    pretrain["budget"] = _int(source, "pretrain.budget", pretrain["budget"], 1)
    pretrain["eval_freq"] = _int(source, "pretrain.eval_freq", pretrain["eval_freq"], 1)
    pretrain["eval_episodes"] = _int(source, "pretrain.eval_episodes", pretrain["eval_episodes"], 1)
    pretrain["eval_seeds"] = list(_ints(source, "pretrain.eval_seeds", pretrain["eval_seeds"]))
    if pretrain["keep"] not in ("last", "best"):
        raise ConfigError(
            source, "pretrain.keep", pretrain["keep"], "expected 'last' (the final model) or 'best' (best evaluated)"
        )
    _check_init_template(source, pretrain["init_from"])
    if not isinstance(pretrain["margin"], (int, float)) or not 0 <= pretrain["margin"] < 1:
        raise ConfigError(source, "pretrain.margin", pretrain["margin"], "expected a success-rate margin in [0, 1)")
    evaluation = _block(source, data, "evaluation", _EVAL)
    evaluation["n_episodes"] = _int(source, "evaluation.n_episodes", evaluation["n_episodes"], 1)
    evaluation["seeds"] = list(_ints(source, "evaluation.seeds", evaluation["seeds"]))
    # envs stepped in lockstep per seed block (sb3_trustcomm.evaluation.vectorised); 1 = one episode at a time
    evaluation["n_envs"] = _int(source, "evaluation.n_envs", evaluation["n_envs"], 1)
    if not isinstance(evaluation["attacks"], list) or not evaluation["attacks"]:
        raise ConfigError(source, "evaluation.attacks", evaluation["attacks"], "expected a non-empty list of attacks")
    labels = [parse_attack_spec(a, source, f"evaluation.attacks[{i}]").label() for i, a in enumerate(evaluation["attacks"])]
    if len(set(labels)) != len(labels):
        raise ConfigError(source, "evaluation.attacks", labels, "the same attack twice")
    retrain = _block(source, data, "retrain", _RETRAIN)
    retrain["n_timesteps"] = _int(source, "retrain.n_timesteps", retrain["n_timesteps"], 1)
    retrain["attack_start"] = _int(source, "retrain.attack_start", retrain["attack_start"])
    parse_attack_spec(retrain["attack"], source, "retrain.attack")
    init = retrain["init_from"]
    if init is not None:
        if not isinstance(init, str) or not (Path(init) / "manifest.json").is_file():
            raise ConfigError(source, "retrain.init_from", init, "expected a checkpoint folder with a manifest.json")
        retrain["init_from"] = str(init)
    return pretrain, evaluation, retrain


def _check_init_template(source: str, template: Any) -> None:
    """``pretrain.init_from``: None or a path template using only ``{scenario}``, ``{env_slug}``, ``{method}``, ``{seed}``."""
    if template is None:
        return
    import string

    if not isinstance(template, str) or not template.strip():
        raise ConfigError(source, "pretrain.init_from", template, "expected a model path template (a string)")
    try:
        fields = {f for _, f, _, _ in string.Formatter().parse(template) if f is not None}
    except ValueError as e:
        raise ConfigError(source, "pretrain.init_from", template, f"not a valid path template ({e})") from e
    unknown = sorted(fields - _INIT_FIELDS)
    if unknown:
        raise ConfigError(source, "pretrain.init_from", template, f"unknown field(s) {unknown}; known: {sorted(_INIT_FIELDS)}")


def _need_init_from(source: str, scenarios: Sequence[ScenarioSpec], retrain: Mapping[str, Any]) -> None:
    for sc in scenarios:
        if "pretrain" not in sc.stages and retrain["init_from"] is None:
            where = f"scenarios.{sc.env_id}.stages"
            raise ConfigError(source, where, list(sc.stages), "without pretrain, retrain.init_from must be set")


def _check_disjoint_episodes(source: str, pretrain: Mapping[str, Any], evaluation: Mapping[str, Any]) -> None:
    """The test episodes (``evaluation``) share none with the episodes that stop pretraining or pick its best model
    (``pretrain.eval_seeds``): a figure measured on the episodes that chose the model would be optimistic."""
    from sb3_trustcomm.evaluation.seeding import overlapping_episodes

    shared_blocks = sorted(set(evaluation["seeds"]) & set(pretrain["eval_seeds"]))
    if shared_blocks:
        raise ConfigError(
            source, "evaluation.seeds", evaluation["seeds"],
            f"shares seed block(s) {shared_blocks} with pretrain.eval_seeds (the stopping / selection episodes); "
            "test episodes must be disjoint from them",
        )  # fmt: skip
    shared = overlapping_episodes(
        evaluation["seeds"], evaluation["n_episodes"], pretrain["eval_seeds"], pretrain["eval_episodes"]
    )
    if shared:
        raise ConfigError(
            source, "evaluation.seeds", evaluation["seeds"],
            f"{len(shared)} test episode(s) are also stopping / selection episodes of pretrain.eval_seeds",
        )  # fmt: skip


def load_spec(path: str | os.PathLike) -> CampaignSpec:
    """Read and validate a campaign YAML (everything but the env registry and zoo entries: see :func:`check_spec`)."""
    source = str(path)
    if not os.path.isfile(source):
        raise ConfigError(source, "<file>", source, "no such campaign spec")
    try:
        data = yaml.safe_load(Path(source).read_text()) or {}
    except yaml.YAMLError as e:
        raise ConfigError(source, "<yaml>", str(e).splitlines()[0], "not valid YAML") from e
    if not isinstance(data, Mapping):
        raise ConfigError(source, "<top level>", data, "expected a mapping")
    _unknown(source, "", data, _TOP)
    for key in ("name", "out", "scenarios", "methods", "seeds"):
        if key not in data:
            raise ConfigError(source, key, None, "required")
    if not isinstance(data["name"], str) or not re.fullmatch(r"[A-Za-z0-9_.-]+", data["name"]):
        raise ConfigError(source, "name", data["name"], "expected a word of letters, digits, '_.-'")
    methods = _load_methods(source, data)
    raw_sc = data["scenarios"]
    if not isinstance(raw_sc, Mapping) or not raw_sc:
        raise ConfigError(source, "scenarios", raw_sc, "expected a mapping {env id: {ceiling: ..., ...}}")
    scenarios = tuple(_load_scenario(source, env_id, sc, methods) for env_id, sc in raw_sc.items())
    pretrain, evaluation, retrain = _load_stage_blocks(source, data)
    _check_disjoint_episodes(source, pretrain, evaluation)
    _need_init_from(source, scenarios, retrain)
    hyper = data.get("hyperparams") or {}
    if not isinstance(hyper, Mapping):
        raise ConfigError(source, "hyperparams", hyper, "expected a mapping merged into every zoo entry")
    for k in ("n_timesteps", "callback", "policy"):
        if k in hyper:
            raise ConfigError(source, f"hyperparams.{k}", hyper[k], "set by the campaign (budget, attack, method)")
    learner = data.get("learner", "ppo")
    if learner not in ("ppo", "a2c"):
        raise ConfigError(source, "learner", learner, "expected 'ppo' or 'a2c'")
    storage = data.get("storage")
    if storage is not None:
        from sb3_trustcomm.experiment.storage import parse_storage

        parse_storage(storage, source, "storage")
    grace = data.get("claim_grace_s", 30.0)
    if isinstance(grace, bool) or not isinstance(grace, (int, float)) or grace <= 0:
        raise ConfigError(source, "claim_grace_s", grace, "expected seconds > 0")
    return CampaignSpec(
        name=data["name"],
        out=str(data["out"]),
        scenarios=scenarios,
        methods=methods,
        seeds=_ints(source, "seeds", data["seeds"]),
        learner=learner,
        storage=storage,
        hyperparams=dict(hyper),
        pretrain=pretrain,
        evaluation=evaluation,
        retrain=retrain,
        checkpoint_freq=_int(source, "checkpoint_freq", data.get("checkpoint_freq", 20_000), 1),
        max_retry=_int(source, "max_retry", data.get("max_retry", 3)),
        claim_grace_s=float(grace),
        threads=_int(source, "threads", data.get("threads", 1), 1),
        source=source,
    )


def check_spec(spec: CampaignSpec) -> None:
    """What needs the registries: every scenario a registered env id, every cell's training stages a valid zoo entry.

    Cheap (no env is built): ``campaign run`` calls it before the first cell, so a bad spec trains nothing.
    """
    import gymnasium as gym

    from sb3_trustcomm.config import _ensure_envs_registered

    _ensure_envs_registered()
    if Path(spec.out).exists() and not Path(spec.out).is_dir():
        raise ConfigError(spec.source, "out", spec.out, "is a file, not a folder: give the campaign's output folder")
    ours = sorted(k for k in gym.registry if k.startswith("TrustComm/"))
    for sc in spec.scenarios:
        if sc.env_id not in gym.registry:
            close = difflib.get_close_matches(sc.env_id, ours, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ConfigError(spec.source, f"scenarios.{sc.env_id}", sc.env_id, f"unknown scenario{hint} (registered: {ours})")
    for cell in spec.cells():
        stages = spec.scenario(cell.env_id).stages
        for stage in ("pretrain", "retrain"):
            if stage in stages:
                spec.run_config(cell, stage)
    _check_attacker_counts(spec)
    _check_init_models(spec)


def _n_agents(env_id: str, cfg: Any) -> int | None:
    """Agents of a cell's env, read from the config dicts without building the env (None: not a TrustComm id)."""
    from sb3_trustcomm.envs import ENV_IDS
    from sb3_trustcomm.envs.scenarios import get_scenario_class

    if cfg.n_agents is not None:
        return int(cfg.n_agents)
    reg = ENV_IDS.get(env_id)
    if reg is None:
        return None
    base = {**get_scenario_class(reg["scenario"]).default_config(), **reg.get("base_config", {})}
    return int(base["n_agents"]) if "n_agents" in base else None


def _check_attacker_counts(spec: CampaignSpec) -> None:
    """Every attacker count of a scenario fits its cells' teams (else the zero-shot stage would fail after training)."""
    for cell in spec.cells():
        sc = spec.scenario(cell.env_id)
        if "zero_shot" not in sc.stages or not sc.attackers:
            continue
        n = _n_agents(cell.env_id, spec.run_config(cell, "pretrain"))
        if n is not None and max(sc.attackers) > n:
            where = f"scenarios.{cell.env_id}.attackers"
            raise ConfigError(spec.source, where, list(sc.attackers), f"more attackers than the {n} agents of cell {cell.key}")


def _check_init_models(spec: CampaignSpec) -> None:
    """Every cell that starts from ``retrain.init_from`` has its checkpoint there, listed in the manifest with a
    matching sha256 (:func:`~sb3_trustcomm.experiment.campaign.manifest.load_manifest` refuses a corrupt file); every
    cell warm-started by ``pretrain.init_from`` has its model file."""
    for cell in spec.cells():
        path = spec.pretrain_init(cell)
        if path is not None and "pretrain" in spec.scenario(cell.env_id).stages and not path.is_file():
            template = spec.pretrain["init_from"]
            raise ConfigError(spec.source, "pretrain.init_from", template, f"no model {path} for cell {cell.key}")
    cells = [c for c in spec.cells() if "pretrain" not in spec.scenario(c.env_id).stages]
    if not cells:
        return
    from sb3_trustcomm.experiment.campaign.manifest import load_manifest

    root = Path(spec.retrain["init_from"])
    listed = {Path(e["path"]).as_posix() for e in load_manifest(root, verify=True)}
    for cell in cells:
        rel = spec.init_model(cell).relative_to(root).as_posix()
        if rel not in listed:
            raise ConfigError(spec.source, "retrain.init_from", str(root), f"no shipped checkpoint {rel} for cell {cell.key}")
