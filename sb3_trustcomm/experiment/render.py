"""Render an episode with the communication graph and trust scores drawn over highway-env's frame (paper Fig. 6).

Each frame shows highway-env's ``rgb_array`` image; on top, one arrow per scheduled link (sender -> receiver, from the
policy's ``last_comm["adjacency"]``) coloured by the trust the receivers put in the sender (green = trusted, red =
distrusted; dashed = blocked and reconstructed), the agent index with its current trust score, attackers as red squares,
and the scenario's static occluders (buildings, config key ``occluders``) as filled brown polygons over the road.
World positions are mapped to pixels with the viewer's own ``sim_surface.pos2pix``. For an env without an image
(the toy ``CommRelay``), the graph is drawn on the agents' normalised poses instead.

``backend="batched"`` plays the episode in one world of the batched simulator (:mod:`sb3_trustcomm.batched`) and
draws it with the same viewer on a highway-env copy of that world (:class:`~sb3_trustcomm.batched.SingleWorldEnv`),
so the look, the pixel mapping and the occluders are the highway-env backend's.

Outputs in ``out_dir``: ``frame_<t>.png``, ``episode.gif`` (unless ``gif=False``), ``trust_heatmap.png`` (trust per
sender over the episode) and ``episode.json`` (per-step trust, blocked, adjacency, positions), all written atomically.
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from sb3_trustcomm.experiment.figures import draw_comm_graph, plot_trust_heatmap

__all__ = ["occluder_pixels", "render_episode", "world_to_pixels"]


def _scenario(env: Any) -> Any:
    base = env.unwrapped
    return getattr(base, "scenario", base)


def world_to_pixels(env: Any, positions: np.ndarray) -> np.ndarray | None:
    """Pixel coordinates of world ``positions (N, 2)`` in the last rendered frame (None without a viewer)."""
    viewer = getattr(_scenario(env), "viewer", None)
    surface = getattr(viewer, "sim_surface", None)
    if surface is None:
        return None
    return np.array([surface.pos2pix(float(x), float(y)) for x, y in positions], dtype=float)


def _first_row(x: Any) -> np.ndarray | None:
    if x is None:
        return None
    arr = x.detach().cpu().numpy() if hasattr(x, "detach") else np.asarray(x)
    return arr[0] if arr.ndim >= 1 else arr


def _figure_to_array(fig: Any) -> np.ndarray:
    fig.canvas.draw()
    arr = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return arr


def occluder_pixels(env: Any) -> list[np.ndarray]:
    """Pixel polygons ``(V, 2)`` of the scenario's static occluders (config key ``occluders``) in the last rendered
    frame; empty without occluders or without a viewer."""
    polygons = getattr(_scenario(env), "config", {}).get("occluders") or []
    pixels = [world_to_pixels(env, np.asarray(p, dtype=float).reshape(-1, 2)) for p in polygons]
    return [p for p in pixels if p is not None]


def _draw_frame(
    frame: np.ndarray | None,
    pix: np.ndarray,
    comm: dict[str, np.ndarray | None],
    attackers: list[int],
    step: int,
    eta_trust: float | None,
    occluders: list[np.ndarray] | None = None,
) -> np.ndarray:
    if frame is not None:
        h, w = frame.shape[:2]
        fig = plt.figure(figsize=(w / 100, h / 100), dpi=100)
        ax = fig.add_axes((0, 0, 1, 1))
        ax.imshow(frame)
        ax.set_xlim(0, w)
        ax.set_ylim(h, 0)
    else:
        fig = plt.figure(figsize=(4, 4), dpi=100)
        ax = fig.add_axes((0.05, 0.05, 0.9, 0.85))
        ax.set_xlim(-1.1, 1.1)
        ax.set_ylim(-1.1, 1.1)
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
    ax.axis("off") if frame is not None else None
    for polygon in occluders or []:  # buildings drawn over the road, under the communication graph
        ax.add_patch(plt.Polygon(polygon, closed=True, facecolor="#b08d62", edgecolor="#5a4630", alpha=0.9, zorder=2))
    n = len(pix)
    adjacency = comm.get("adjacency")
    adjacency = adjacency if adjacency is not None else comm.get("comm_mask")
    adjacency = adjacency if adjacency is not None else np.zeros((n, n))
    draw_comm_graph(
        ax,
        pix,
        adjacency > 0.5,
        trust=comm.get("trust"),
        blocked=comm.get("blocked"),
        attackers=attackers,
        alive=None if comm.get("alive") is None else comm["alive"] > 0.5,
    )
    thr = f", eta_trust={eta_trust:.2f}" if eta_trust is not None else ""
    ax.text(
        0.01, 0.99, f"step {step}{thr}", transform=ax.transAxes, va="top", fontsize=8,
        bbox={"facecolor": "white", "alpha": 0.7, "linewidth": 0},
    )  # fmt: skip
    return _figure_to_array(fig)


def render_episode(
    model: Any,
    env_id: str,
    out_dir: str | os.PathLike,
    attack: Any = None,
    seed: int = 0,
    env_config: dict[str, Any] | None = None,
    max_steps: int = 200,
    gif: bool = True,
    fps: int = 5,
    png_every: int = 1,
    normalize_obs: Any = None,
    backend: str = "highway-env",
) -> Path:
    """Play one deterministic episode of ``model`` on ``env_id`` and write the annotated frames (see module doc).

    :param attack: None, an :class:`~sb3_trustcomm.config.AttackSpec`, a registry spec or a ``MessageAttack``
    :param normalize_obs: applied to each observation before ``predict`` (a model trained with ``normalize``)
    :param backend: ``"highway-env"`` (the gym env) or ``"batched"`` (one batched world, drawn on a highway-env copy)
    :returns: the GIF path (or the folder when ``gif=False``)
    """
    import gymnasium as gym

    from sb3_trustcomm.attacks.registry import resolve_attack
    from sb3_trustcomm.config import AttackSpec, _ensure_envs_registered
    from sb3_trustcomm.evaluation import get_policy_attack, policy_eta_trust
    from sb3_trustcomm.io import atomic_write_bytes, atomic_write_json

    _ensure_envs_registered()
    if backend not in ("highway-env", "batched"):
        from sb3_trustcomm.envs.config import ConfigError

        raise ConfigError(f"backend={backend!r} is invalid: must be 'highway-env' or 'batched'")
    if not os.environ.get("XDG_RUNTIME_DIR"):  # SDL (highway-env's pygame viewer) complains on stderr without one
        import tempfile

        os.environ["XDG_RUNTIME_DIR"] = tempfile.mkdtemp(prefix="xdg-")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    attack_obj = attack.build() if isinstance(attack, AttackSpec) else resolve_attack(attack)
    from gymnasium.envs.registration import load_env_creator

    if backend == "batched":
        from sb3_trustcomm.batched import SingleWorldEnv, make_batched_vec_env

        env: Any = SingleWorldEnv(make_batched_vec_env(env_id, n_envs=1, seed=seed, config=dict(env_config or {})))
        can_render = True
    else:
        creator = load_env_creator(gym.spec(env_id).entry_point)
        can_render = "rgb_array" in (getattr(creator, "metadata", {}).get("render_modes") or [])
        env = gym.make(env_id, config=dict(env_config or {}), render_mode="rgb_array" if can_render else None)
    policy = model.policy
    previous = get_policy_attack(policy)
    eta = policy_eta_trust(policy)
    frames: list[np.ndarray] = []
    log: dict[str, list[Any]] = {"trust": [], "blocked": [], "adjacency": [], "positions": [], "reward": []}
    try:
        policy.set_attack(attack_obj)
        obs, _ = env.reset(seed=seed)
        attackers = [int(i) for i in np.flatnonzero(obs.get("attacker", np.zeros(0)) > 0.5)]
        for t in range(max_steps):
            action, _ = model.predict(obs if normalize_obs is None else normalize_obs(obs), deterministic=True)
            comm = {k: _first_row(v) for k, v in getattr(policy, "last_comm", {}).items()}
            frame = env.render() if can_render else None
            scenario = _scenario(env)
            pix = None
            if frame is not None and hasattr(scenario, "agent_positions"):
                pix = world_to_pixels(env, np.asarray(scenario.agent_positions()))
            if pix is None:
                frame = None
                pix = np.asarray(obs["pose"])[:, :2]
            if t % png_every == 0:
                occluders = occluder_pixels(env) if frame is not None else None
                img = _draw_frame(frame, pix, comm, attackers, t, eta, occluders)
                frames.append(img)
                buf = io.BytesIO()
                plt.imsave(buf, img, format="png")
                atomic_write_bytes(out / f"frame_{t:03d}.png", buf.getvalue())
            for key in ("trust", "blocked", "adjacency"):
                log[key].append(None if comm.get(key) is None else np.asarray(comm[key], dtype=float).tolist())
            log["positions"].append(np.asarray(pix, dtype=float).tolist())
            obs, reward, terminated, truncated, info = env.step(action)
            log["reward"].append(float(reward))
            if terminated or truncated:
                log["is_success"] = [bool(info.get("is_success", False))]
                break
    finally:
        policy.set_attack(previous)
        env.close()
    atomic_write_json(
        out / "episode.json", {"env_id": env_id, "backend": backend, "seed": seed, "attackers": attackers, **log}
    )
    steps = [t for t, row in enumerate(log["trust"]) if row is not None]
    if steps:
        trust = np.array([log["trust"][t] for t in steps])
        heard = None
        if trust.ndim == 2 and all(log["adjacency"][t] is not None for t in steps):
            adjacency = np.array([log["adjacency"][t] for t in steps])  # (T, receiver, sender)
            heard = adjacency.sum(axis=1) > 0 if adjacency.shape == (*trust.shape, trust.shape[1]) else None
        extra = {} if heard is None else {"heard": heard, "title": "Average trust received per sender (grey: not heard)"}
        plot_trust_heatmap(trust, out / "trust_heatmap.png", attackers=attackers, eta_trust=eta, **extra)
    if not gif:
        return out
    import imageio.v2 as imageio

    shape = frames[0].shape
    frames = [f if f.shape == shape else np.resize(f, shape) for f in frames]
    buf = io.BytesIO()
    imageio.mimsave(buf, frames, format="GIF", duration=1.0 / fps, loop=0)
    gif_path = out / "episode.gif"
    atomic_write_bytes(gif_path, buf.getvalue())
    return gif_path
