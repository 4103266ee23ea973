"""Figures and markdown tables (matplotlib, Agg backend; every file is written atomically).

* :func:`plot_learning_curves` - success rate / return vs timesteps with the attack start dashed (paper Fig. 5), from
  the SB3 ``progress.csv`` of run folders (falling back to the ``monitor/*.monitor.csv`` episode logs);
* :func:`plot_trust_heatmap` and :func:`plot_comm_graph` - trust over an episode and the communication graph (Fig. 6);
* :func:`plot_success_vs_attackers` - zero-shot success vs number of attackers (Fig. 7 / Table II), and
  :func:`plot_metric_vs_attackers` for any other metric (team return, action flips);
* :func:`plot_optuna` - optimisation history, intermediate values (pruning) and parameter importances;
* :func:`results_markdown_table` and :func:`write_report` - the ``trustcomm report`` command.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

__all__ = [
    "metric",
    "plot_comm_graph",
    "plot_learning_curves",
    "plot_metric_vs_attackers",
    "plot_optuna",
    "plot_success_vs_attackers",
    "plot_trust_heatmap",
    "read_monitor",
    "read_progress",
    "results_markdown_table",
    "save_figure",
    "write_report",
]

SUCCESS_KEYS = ("success_rate_mean", "success_mean", "success_rate", "success")
SUCCESS_STD_KEYS = ("success_rate_std", "success_std")


def save_figure(fig: Any, path: str | os.PathLike, dpi: int = 120) -> Path:
    """Save a matplotlib figure atomically (PNG/PDF/SVG by suffix) and close it."""
    from sb3_trustcomm.io import atomic_write_bytes

    path = Path(path)
    buf = io.BytesIO()
    fig.savefig(buf, format=path.suffix.lstrip(".") or "png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
    return path


# ---------------------------------------------------------------------------------------------------------- log files
def _read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        lines = [line for line in f if not line.startswith("#")]
    return list(csv.DictReader(lines))


def _float(v: Any) -> float:
    if isinstance(v, str) and v in ("True", "False"):
        return float(v == "True")
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def read_progress(run_dir: str | os.PathLike) -> dict[str, np.ndarray]:
    """SB3 ``progress.csv`` (plus ``progress.<k>.csv`` segments left by ``--resume``) as columns sorted by timesteps."""
    run_dir = Path(run_dir)
    files = [*sorted(run_dir.glob("progress.*.csv"), key=lambda p: int(p.stem.split(".")[1])), run_dir / "progress.csv"]
    rows: list[dict[str, str]] = []
    for f in files:
        if f.is_file() and f.stat().st_size > 0:
            rows.extend(_read_csv(f))
    if not rows:
        return {}
    keys = sorted({k for r in rows for k in r})
    cols = {k: np.array([_float(r.get(k)) for r in rows]) for k in keys}
    if "time/total_timesteps" in cols:
        steps = cols["time/total_timesteps"]
        order = np.argsort(steps, kind="stable")
        _, first = np.unique(steps[order], return_index=True)  # drop rows repeated after a resume
        idx = order[first]
        cols = {k: v[idx] for k, v in cols.items()}
    return cols


def read_monitor(run_dir: str | os.PathLike) -> dict[str, np.ndarray]:
    """Episode logs (``monitor/*.monitor.csv``) merged in wall-clock order with cumulative timesteps."""
    files = sorted(Path(run_dir).glob("**/*.monitor.csv"))
    eps: list[tuple[float, float, float, float]] = []
    for f in files:
        with open(f) as fh:
            header = json.loads(fh.readline()[1:] or "{}")
        t0 = float(header.get("t_start", 0.0))
        for r in _read_csv(f):
            eps.append((t0 + _float(r.get("t")), _float(r.get("r")), _float(r.get("l")), _float(r.get("is_success"))))
    if not eps:
        return {}
    eps.sort()
    arr = np.array(eps)
    return {"t": arr[:, 0], "r": arr[:, 1], "l": arr[:, 2], "is_success": arr[:, 3], "timesteps": np.cumsum(arr[:, 2])}


def _smooth(y: np.ndarray, k: int) -> np.ndarray:
    if k <= 1 or len(y) < k:
        return y
    kernel = np.ones(k) / k
    pad = np.concatenate([np.full(k - 1, y[0]), y])
    return np.convolve(pad, kernel, mode="valid")


def _run_meta(run_dir: Path) -> dict[str, Any]:
    p = run_dir / "run.json"
    return json.loads(p.read_text()) if p.is_file() else {}


def learning_curve(run_dir: str | os.PathLike, metric_name: str = "success") -> tuple[np.ndarray, np.ndarray]:
    """(timesteps, values) of one run for ``success`` or ``return``, from progress.csv or the monitor files."""
    cols = read_progress(run_dir)
    key = "rollout/success_rate" if metric_name == "success" else "rollout/ep_rew_mean"
    if cols and key in cols and np.isfinite(cols[key]).any():
        x, y = cols["time/total_timesteps"], cols[key]
        ok = np.isfinite(y)
        return x[ok], y[ok]
    mon = read_monitor(run_dir)
    if not mon:
        return np.array([]), np.array([])
    y = mon["is_success"] if metric_name == "success" else mon["r"]
    ok = np.isfinite(y)
    return mon["timesteps"][ok], _smooth(y[ok], 20)


def plot_learning_curves(
    runs: Mapping[str, str | os.PathLike | Sequence[str | os.PathLike]],
    path: str | os.PathLike,
    metric_name: str = "success",
    attack_start: int | None = None,
    title: str | None = None,
) -> Path:
    """Fig. 5: one curve per label (mean +- std over the runs given for it), the attack start as a dashed line.

    :param runs: label -> run folder, or label -> list of run folders (seeds)
    :param attack_start: timestep of the attack switch; default: from the runs' ``run.json``
    """
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    starts = []
    for label, dirs in runs.items():
        dirs = [dirs] if isinstance(dirs, (str, os.PathLike)) else list(dirs)
        curves = [learning_curve(d, metric_name) for d in dirs]
        curves = [(x, y) for x, y in curves if len(x)]
        starts += [_run_meta(Path(d)).get("attack_start") for d in dirs]
        if not curves:
            continue
        grid = np.unique(np.concatenate([x for x, _ in curves]))
        ys = np.stack([np.interp(grid, x, y) for x, y in curves])
        mean, std = ys.mean(0), ys.std(0)
        (line,) = ax.plot(grid, mean, label=label)
        if len(curves) > 1:
            ax.fill_between(grid, mean - std, mean + std, color=line.get_color(), alpha=0.2)
    start = attack_start if attack_start is not None else next((s for s in starts if s is not None), None)
    if start is not None:
        ax.axvline(start, color="k", linestyle="--", linewidth=1, label=f"attack starts ({start})")
    ax.set_xlabel("timesteps")
    ax.set_ylabel("success rate" if metric_name == "success" else "team return")
    if metric_name == "success":
        ax.set_ylim(-0.02, 1.02)
    ax.set_title(title or ("Training under attack" if start is not None else "Training"))
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return save_figure(fig, path)


# -------------------------------------------------------------------------------------------------------- Fig. 6 / 7
def plot_trust_heatmap(
    trust: np.ndarray,
    path: str | os.PathLike,
    attackers: Iterable[int] = (),
    eta_trust: float | None = None,
    title: str = "Average trust received per sender",
) -> Path:
    """Trust heatmap over an episode: ``trust`` is ``(T, N)`` (mean trust in each sender) or ``(T, N, N)``.

    For ``(T, N, N)`` (receiver i, sender j) the mean over receivers that hear j is taken (NaN = nobody hears j).
    """
    trust = np.asarray(trust, dtype=float)
    if trust.ndim == 3:
        with np.errstate(invalid="ignore"):
            trust = np.nanmean(np.where(np.isfinite(trust), trust, np.nan), axis=1)
    fig, ax = plt.subplots(figsize=(6.4, 0.5 + 0.45 * trust.shape[1]))
    im = ax.imshow(trust.T, aspect="auto", cmap="RdYlGn", vmin=0.0, vmax=1.0, interpolation="nearest")
    attackers = set(attackers)
    ax.set_yticks(range(trust.shape[1]))
    ax.set_yticklabels([f"agent {j}" + (" (attacker)" if j in attackers else "") for j in range(trust.shape[1])])
    ax.set_xlabel("step")
    cbar = fig.colorbar(im, ax=ax)
    cbar.set_label("trust $\\eta_j$")
    if eta_trust is not None:
        cbar.ax.axhline(eta_trust, color="k", linewidth=1.5)
    ax.set_title(title)
    return save_figure(fig, path)


def draw_comm_graph(
    ax: Any,
    positions: np.ndarray,
    adjacency: np.ndarray,
    trust: np.ndarray | None = None,
    blocked: np.ndarray | None = None,
    attackers: Iterable[int] = (),
    alive: np.ndarray | None = None,
    labels: bool = True,
) -> None:
    """Draw agents at ``positions (N, 2)``, links ``adjacency[i, j]`` (receiver i hears sender j) on ``ax``.

    ``trust`` / ``blocked`` are per sender ``(N,)`` (the policy's ``last_comm``) or receiver x sender ``(N, N)``.

    Links are coloured by the receiver's trust in the sender (green trusted, red distrusted); blocked links are
    dashed. Attackers are drawn as red squares.
    """
    positions = np.asarray(positions, dtype=float)
    n = len(positions)
    attackers = set(attackers)
    cmap = plt.get_cmap("RdYlGn")
    for i in range(n):
        for j in range(n):
            if i == j or not adjacency[i, j] or (alive is not None and not (alive[i] and alive[j])):
                continue
            t = 1.0 if trust is None else float(trust[i, j] if np.ndim(trust) == 2 else trust[j])
            is_blocked = False if blocked is None else bool(blocked[i, j] if np.ndim(blocked) == 2 else blocked[j])
            (xj, yj), (xi, yi) = positions[j], positions[i]
            ax.annotate(
                "",
                xy=(xi, yi),
                xytext=(xj, yj),
                arrowprops={
                    "arrowstyle": "->",
                    "color": cmap(t if np.isfinite(t) else 0.0),
                    "linestyle": "--" if is_blocked else "-",
                    "linewidth": 1.5,
                    "alpha": 0.9,
                    "shrinkA": 6,
                    "shrinkB": 6,
                },
            )
    for k in range(n):
        if alive is not None and not alive[k]:
            continue
        x, y = positions[k]
        ax.scatter(
            [x], [y], s=110, marker="s" if k in attackers else "o", c="red" if k in attackers else "royalblue", zorder=3
        )
        if labels:
            score = ""
            if trust is not None:
                col = np.asarray(trust, dtype=float)
                col = col[:, k] if col.ndim == 2 else col[k : k + 1]
                col = col[np.isfinite(col)]
                if col.size:
                    score = f" {col.mean():.2f}"
            ax.annotate(f"{k}{score}", (x, y), textcoords="offset points", xytext=(6, 6), fontsize=8, color="k", zorder=4)


def plot_comm_graph(
    positions: np.ndarray,
    adjacency: np.ndarray,
    path: str | os.PathLike,
    trust: np.ndarray | None = None,
    blocked: np.ndarray | None = None,
    attackers: Iterable[int] = (),
    title: str = "Communication graph",
) -> Path:
    """Fig. 6 (one frame): the scheduler's graph with trust-coloured links, blocked links dashed."""
    fig, ax = plt.subplots(figsize=(5, 5))
    draw_comm_graph(ax, positions, adjacency, trust, blocked, attackers)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


def plot_success_vs_attackers(
    data: Mapping[str, Sequence[tuple[int, float, float]]],
    path: str | os.PathLike,
    title: str = "Zero-shot success vs number of attackers",
) -> Path:
    """Fig. 7: ``data[method] = [(n_attackers, mean_success, std_success), ...]``."""
    return plot_metric_vs_attackers(data, path, ylabel="success rate", title=title, ylim=(-0.02, 1.02))


def plot_metric_vs_attackers(
    data: Mapping[str, Sequence[tuple[int, float, float]]],
    path: str | os.PathLike,
    ylabel: str,
    title: str = "",
    ylim: tuple[float, float] | None = None,
) -> Path:
    """One line per method with error bars: ``data[method] = [(n_attackers, mean, std), ...]``."""
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    for method, points in data.items():
        pts = sorted(points)
        x = [p[0] for p in pts]
        y = np.array([p[1] for p in pts])
        s = np.array([p[2] for p in pts])
        ax.errorbar(x, y, yerr=s, marker="o", capsize=3, label=method)
    ax.set_xticks(sorted({p[0] for points in data.values() for p in points}))
    ax.set_xlabel("number of attackers")
    ax.set_ylabel(ylabel)
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    return save_figure(fig, path)


def plot_optuna(study: Any, out_dir: str | os.PathLike, prefix: str = "optuna") -> list[Path]:
    """History, intermediate values (pruning) and parameter importances of an Optuna study, as PNGs."""
    import warnings

    import optuna
    from optuna.visualization import matplotlib as ovm

    out_dir = Path(out_dir)
    written: list[Path] = []
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    plots = [("history", ovm.plot_optimization_history), ("intermediate", ovm.plot_intermediate_values)]
    if len(complete) >= 2 and len({tuple(sorted(t.params.items())) for t in complete}) >= 2:
        plots.append(("importances", ovm.plot_param_importances))
    for name, fn in plots:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ax = fn(study)
        except (ValueError, RuntimeError, ZeroDivisionError) as e:  # too few trials for this plot
            print(f"optuna plot {name!r} skipped: {e}")
            continue
        fig = ax.figure if hasattr(ax, "figure") else np.ravel(ax)[0].figure
        written.append(save_figure(fig, out_dir / f"{prefix}_{name}.png"))
    return written


# ------------------------------------------------------------------------------------------------------------- tables
def metric(d: Mapping[str, Any], names: Sequence[str], default: float = math.nan) -> float:
    """First of ``names`` present in ``d`` (also looked up under ``d['metrics']``) as a float."""
    nested = [d.get(k) for k in ("metrics", "detection") if isinstance(d.get(k), Mapping)]
    for src in (d, *nested):
        for n in names:
            v = src.get(n)
            if isinstance(v, Mapping) and "mean" in v:
                v = v["mean"]
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                return float(v)
    return default


def _fmt(v: float, pct: bool = False) -> str:
    if not np.isfinite(v):
        return "-"
    return f"{100 * v:.1f}" if pct else f"{v:.3g}"


def results_markdown_table(payload: Mapping[str, Any]) -> str:
    """Markdown table of an ``evaluate`` JSON payload (``{"results": [...]}``) or a list of result dicts."""
    results = payload.get("results", []) if isinstance(payload, Mapping) else list(payload)
    head = "| attack | success % | +- | team return | collision % | steps attacked % | trust ROC AUC | precision | recall |"
    lines = [head, "|" + "---|" * 9]
    for r in results:
        lines.append(
            "| "
            + " | ".join(
                [
                    str(r.get("attack_label") or r.get("attack") or "clean"),
                    _fmt(metric(r, SUCCESS_KEYS), True),
                    _fmt(metric(r, SUCCESS_STD_KEYS), True),
                    _fmt(metric(r, ("team_return_mean", "return_mean", "team_return", "mean_return"))),
                    _fmt(metric(r, ("collision_rate_mean", "collision_rate", "collisions")), True),
                    _fmt(metric(r, ("attacked_fraction_mean", "steps_attacked", "attack_rate", "fraction_attacked")), True),
                    _fmt(metric(r, ("roc_auc", "trust_auc"))),
                    _fmt(metric(r, ("trust_precision", "precision"))),
                    _fmt(metric(r, ("trust_recall", "recall"))),
                ]
            )
            + " |"
        )
    return "\n".join(lines)


def _attack_count(payload: Mapping[str, Any]) -> int | None:
    cfg = ((payload.get("env_kwargs") or {}).get("config") or {}) if isinstance(payload.get("env_kwargs"), Mapping) else {}
    attackers = cfg.get("attackers", payload.get("n_attackers"))
    if isinstance(attackers, int):
        return attackers
    if isinstance(attackers, (list, tuple)):
        return len(attackers)
    return None


def _report_runs(run_dirs: list[Path], out_dir: Path) -> list[str]:
    labels: dict[str, list[Path]] = {}
    for d in run_dirs:
        meta = _run_meta(d)
        labels.setdefault(f"{meta.get('method', d.name)} ({meta.get('env_id', '?')})", []).append(d)
    md: list[str] = []
    for metric_name in ("success", "return"):
        fig = plot_learning_curves(labels, out_dir / f"learning_curves_{metric_name}.png", metric_name)
        md += [f"![learning curves ({metric_name})]({fig.name})", ""]
    md += ["## Runs", "", "| run | method | env | timesteps | final success % |", "|---|---|---|---|---|"]
    for d in run_dirs:
        meta = _run_meta(d)
        x, y = learning_curve(d, "success")
        steps = int(x[-1]) if len(x) else "-"
        final = _fmt(float(y[-1]) if len(y) else math.nan, True)
        md.append(f"| {d} | {meta.get('method', '-')} | {meta.get('env_id', '-')} | {steps} | {final} |")
    return [*md, ""]


def _report_evals(evals: list[Path], out_dir: Path) -> list[str]:
    md: list[str] = []
    by_attackers: dict[str, list[tuple[int, float, float]]] = {}
    for e in evals:
        payload = json.loads(Path(e).read_text())
        title = f"{payload.get('method') or ''} {payload.get('env_id') or ''}".strip() or str(e)
        episodes = f"{payload.get('n_episodes', '?')} episodes x seeds {payload.get('seeds', '?')}"
        md += [f"## Evaluation: {title}", "", f"`{e}`, {episodes}", "", results_markdown_table(payload), ""]
        n_att = _attack_count(payload)
        if n_att is None:
            continue
        for r in payload.get("results", []):
            label = r.get("attack_label") or r.get("attack") or "clean"
            if label == "clean" and n_att > 0:
                continue
            by_attackers.setdefault(f"{payload.get('method') or 'model'} / {label}", []).append(
                (n_att, metric(r, SUCCESS_KEYS), float(np.nan_to_num(metric(r, SUCCESS_STD_KEYS))))
            )
    if any(len({p[0] for p in pts}) > 1 for pts in by_attackers.values()):
        fig = plot_success_vs_attackers(by_attackers, out_dir / "success_vs_attackers.png")
        md += ["## Success vs number of attackers", "", f"![success vs attackers]({fig.name})", ""]
    return md


def _report_study(storage: str, study_name: str | None, out_dir: Path) -> list[str]:
    import optuna

    from sb3_trustcomm.tuning import make_storage

    st = make_storage(storage)
    names = [study_name] if study_name else [s.study_name for s in optuna.get_all_study_summaries(st)]
    md: list[str] = []
    for name in names:
        study = optuna.load_study(study_name=name, storage=st)
        md += [f"## Optuna study `{name}`", ""]
        try:
            best = study.best_trial
            md += [f"best value {best.value:.4g} (trial {best.number}): `{best.params}`", ""]
        except ValueError:
            md += ["no completed trial yet", ""]
        for fig in plot_optuna(study, out_dir, prefix=f"optuna_{name}"):
            md += [f"![{fig.stem}]({fig.name})", ""]
    return md


def check_eval_json(path: str | os.PathLike) -> None:
    """Raise ``ValueError`` naming ``path`` unless it is a complete evaluation JSON (``{"results": [{...}, ...]}``)."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"evaluation JSON {str(path)!r} is unreadable, corrupt or truncated: {exc}") from None
    results = data.get("results") if isinstance(data, dict) else None
    if not isinstance(results, list) or not all(isinstance(r, dict) for r in results):
        raise ValueError(f"evaluation JSON {str(path)!r} has no 'results' list (not written by trustcomm evaluate?)")
    for i, r in enumerate(results):
        missing = [k for k in ("label", "success_rate_mean") if k not in r]
        if missing:
            raise ValueError(f"evaluation JSON {str(path)!r}: results[{i}] lacks {missing}")


def write_report(
    inputs: Sequence[str | os.PathLike],
    out_dir: str | os.PathLike,
    storage: str | None = None,
    study_name: str | None = None,
) -> Path:
    """``trustcomm report``: ``report.md`` with learning curves and a table of the run folders, a table per evaluation
    JSON, success vs number of attackers when the JSONs differ in attacker count, and Optuna plots for a storage."""
    from sb3_trustcomm.io import atomic_write_text

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    md = ["# sb3-trustcomm report", ""]
    run_dirs = [p for p in map(Path, inputs) if p.is_dir()]
    evals = [p for p in map(Path, inputs) if p.suffix == ".json" and p.is_file()]
    evals += [d / "eval.json" for d in run_dirs if (d / "eval.json").is_file()]
    evals = list({p.resolve(): p for p in evals}.values())  # `report run run/eval.json` lists the evaluation once
    for path in evals:
        check_eval_json(path)
    if run_dirs:
        md += _report_runs(run_dirs, out_dir)
    md += _report_evals(evals, out_dir)
    if storage:
        md += _report_study(storage, study_name, out_dir)
    report = out_dir / "report.md"
    atomic_write_text(report, "\n".join(md))
    return report
