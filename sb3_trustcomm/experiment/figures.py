"""Figures (matplotlib, Agg backend; every file is written atomically).

* :func:`plot_learning_curves` - success rate / return vs timesteps with the attack start dashed (paper Fig. 5), from
  the run folders' logs (:mod:`~sb3_trustcomm.experiment.logs`);
* :func:`plot_trust_heatmap` and :func:`plot_comm_graph` - trust over an episode and the communication graph (Fig. 6);
  :func:`plot_episode_sequence` - both in one figure, the graph at a few steps of an episode above the trust heatmap;
* :func:`plot_success_vs_attackers` - zero-shot success vs number of attackers (Fig. 7 / Table II), and
  :func:`plot_metric_vs_attackers` for any other metric (team return, action flips);
* :func:`plot_optuna` - optimisation history, intermediate values (pruning) and parameter importances."""

from __future__ import annotations

import io
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from sb3_trustcomm.experiment.logs import learning_curve, read_run_meta

__all__ = [
    "draw_comm_graph",
    "plot_comm_graph",
    "plot_episode_sequence",
    "plot_learning_curves",
    "plot_metric_vs_attackers",
    "plot_optuna",
    "plot_success_vs_attackers",
    "plot_trust_heatmap",
    "save_figure",
]


def save_figure(fig: Any, path: str | os.PathLike, dpi: int = 120) -> Path:
    """Save a matplotlib figure atomically (PNG/PDF/SVG by suffix) and close it."""
    from sb3_trustcomm.io import atomic_write_bytes

    path = Path(path)
    buf = io.BytesIO()
    fig.savefig(buf, format=path.suffix.lstrip(".") or "png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
    return path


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
        starts += [read_run_meta(Path(d)).get("attack_start") for d in dirs]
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
    heard: np.ndarray | None = None,
) -> Path:
    """Trust heatmap over an episode: ``trust`` is ``(T, N)`` (mean trust in each sender) or ``(T, N, N)``.

    For ``(T, N, N)`` (receiver i, sender j) the mean over receivers that hear j is taken (NaN = nobody hears j).
    ``heard``: optional ``(T, N)`` booleans, sender j heard by at least one receiver at step t; the other cells are
    NaN. NaN cells are drawn grey (a sender that has arrived or is out of range is not distrusted).
    """
    trust = np.asarray(trust, dtype=float)
    if trust.ndim == 3:
        with np.errstate(invalid="ignore"):
            trust = np.nanmean(np.where(np.isfinite(trust), trust, np.nan), axis=1)
    if heard is not None:
        trust = np.where(np.asarray(heard, dtype=bool), trust, np.nan)
    fig, ax = plt.subplots(figsize=(6.4, 0.5 + 0.45 * trust.shape[1]))
    cmap = plt.get_cmap("RdYlGn").copy()
    cmap.set_bad("0.85")
    im = ax.imshow(trust.T, aspect="auto", cmap=cmap, vmin=0.0, vmax=1.0, interpolation="nearest")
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


def plot_episode_sequence(
    episode: Mapping[str, Any],
    path: str | os.PathLike,
    n_panels: int = 4,
    eta_trust: float | None = None,
    title: str | None = None,
) -> Path:
    """Fig. 6 as one figure: the communication graph at ``n_panels`` evenly spaced steps of an episode (top row), the
    trust in each sender over the episode (grey: nobody hears it) and how many receivers the graph delivers each
    attacker's message to, step by step (bottom).

    :param episode: what :func:`~sb3_trustcomm.experiment.render.render_episode` writes to ``episode.json``:
        ``positions`` ``(T, N, 2)``, ``adjacency`` ``(T, N, N)`` (receiver, sender), ``trust`` / ``blocked``
        ``(T, N)`` or None per step (a network without TrustNet), ``attackers``
    :raises ValueError: for an episode without steps or without the graph
    """
    positions, adjacency = episode.get("positions") or [], episode.get("adjacency") or []
    if not positions or len(adjacency) != len(positions) or any(a is None for a in adjacency):
        raise ValueError("episode has no steps with a communication graph (positions and adjacency per step needed)")
    pos, adj = np.asarray(positions, dtype=float), np.asarray(adjacency, dtype=float)
    steps, n = adj.shape[0], adj.shape[1]
    attackers = [int(a) for a in episode.get("attackers") or []]
    trust_rows, blocked_rows = episode.get("trust") or [None] * steps, episode.get("blocked") or [None] * steps
    has_trust = all(t is not None for t in trust_rows)
    trust = np.asarray(trust_rows, dtype=float) if has_trust else None
    blocked = np.asarray(blocked_rows, dtype=bool) if all(b is not None for b in blocked_rows) else None
    shown = sorted({round(float(x)) for x in np.linspace(0, steps - 1, min(n_panels, steps))})
    fig = plt.figure(figsize=(3.2 * len(shown), 6.4))
    grid = fig.add_gridspec(2, len(shown), height_ratios=[1.3, 1.0])
    lo, hi = pos.reshape(-1, 2).min(axis=0), pos.reshape(-1, 2).max(axis=0)
    pad = 0.08 * max(float((hi - lo).max()), 1e-6)
    for k, t in enumerate(shown):
        ax = fig.add_subplot(grid[0, k])
        draw_comm_graph(
            ax, pos[t], adj[t] > 0.5, None if trust is None else trust[t], None if blocked is None else blocked[t],
            attackers,
        )  # fmt: skip
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(hi[1] + pad, lo[1] - pad)  # image convention: y grows downwards (pixels, as the frames)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"step {t}: {int((adj[t] > 0.5).sum())} links", fontsize=9)
    bottom = fig.add_subplot(grid[1, :])
    if trust is not None:
        heard = adj.sum(axis=1) > 0  # (T, N): sender j delivered to someone
        cmap = plt.get_cmap("RdYlGn").with_extremes(bad="0.85")
        im = bottom.imshow(
            np.where(heard, trust, np.nan).T, aspect="auto", cmap=cmap, vmin=0.0, vmax=1.0, interpolation="nearest"
        )
        cbar = fig.colorbar(im, ax=bottom, pad=0.08)
        cbar.set_label("trust $\\eta_j$")
        if eta_trust is not None:
            cbar.ax.axhline(eta_trust, color="k", linewidth=1.5)
        bottom.set_yticks(range(n))
        bottom.set_yticklabels([f"agent {j}" + (" (attacker)" if j in attackers else "") for j in range(n)])
    for t in shown:
        bottom.axvline(t, color="k", linewidth=0.6, alpha=0.4)
    if attackers:
        listeners = bottom.twinx() if trust is not None else bottom
        for j in attackers:
            listeners.step(range(steps), adj[:, :, j].sum(axis=1), where="mid", color="k", linewidth=1.2,
                           label=f"receivers of agent {j}")  # fmt: skip
        listeners.set_ylim(-0.2, n - 0.8)
        listeners.yaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
        listeners.set_ylabel("receivers of the attacker")
    bottom.set_xlabel("step")
    fig.suptitle(title or "Communication graph and trust over an attacked episode")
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
