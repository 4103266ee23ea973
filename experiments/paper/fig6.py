"""Paper Fig. 6: one attacked episode of a learned-scheduler TrustComm model, its communication graph and trust.

Plays one greedy episode with the attack attached (``trustcomm render`` underneath: frames, ``episode.json``, trust
heatmap) and draws ``fig6.png``: the scheduler's graph at a few steps above the trust in each sender over the episode
and the number of receivers the graph delivers the attacker's message to. It prints the links per step and, per
attacker, the share of steps on which the graph delivered its message to at least one receiver.

    python experiments/paper/fig6.py runs/trustcomm_learned/model.zip --env TrustComm/Intersection-v1 --out fig6/
    python experiments/paper/fig6.py MODEL --env TrustComm/CommRelay-v0 --attack gaussian:sigma=0.5 --out fig6/

A model whose policy has no learned scheduler (``policy_kwargs.graph: complete``, or MAGIC without TrustNet) is
refused before anything runs: its graph is ``comm_mask``, not a scheduler's choice.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    from sb3_trustcomm.config import parse_attack_spec
    from sb3_trustcomm.envs.config import ConfigError
    from sb3_trustcomm.evaluation import policy_eta_trust
    from sb3_trustcomm.experiment.figures import plot_episode_sequence
    from sb3_trustcomm.experiment.render import render_episode
    from sb3_trustcomm.experiment.run_resolve import resolve_run
    from sb3_trustcomm.experiment.training import load_model

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model", help="model .zip or a run folder")
    parser.add_argument("--env", help="env id (default: from the run's run.json)")
    parser.add_argument("--attack", default="pgd", help="name[:k=v,...] (default: pgd)")
    parser.add_argument("--attackers", type=int, nargs="+", default=[0], help="attacker agent indices (default: 0)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed")
    parser.add_argument("--max-steps", type=int, default=200, help="episode step limit")
    parser.add_argument("--panels", type=int, default=4, help="graph snapshots in the figure")
    parser.add_argument("--out", default="fig6", help="output folder")
    args = parser.parse_args(argv)
    if args.panels < 1 or args.max_steps < 1:
        parser.error(f"--panels and --max-steps must be >= 1, got {args.panels} and {args.max_steps}")
    try:
        attack = parse_attack_spec(args.attack)
    except (ConfigError, ValueError) as e:
        parser.error(f"--attack {args.attack!r}: {e}")
    run = resolve_run(args.model, args.env)
    if run.error:
        parser.error(run.error)
    model = load_model(run.model_path, learner=run.learner)
    net = model.policy.mlp_extractor
    graph = getattr(getattr(net, "config", None), "graph", None)
    if graph != "learned" or getattr(net, "trust_net", None) is None:
        parser.error(
            f"{run.model_path}: Fig. 6 needs a TrustComm policy with a learned scheduler, got "
            f"{type(model.policy).__name__} with graph={graph!r}"
        )
    config = {**dict((run.env_kwargs or {}).get("config") or {}), "attackers": list(args.attackers)}
    out = Path(args.out)
    render_episode(
        model, run.env_id, out, attack=attack, seed=args.seed, env_config=config, max_steps=args.max_steps, gif=False,
        png_every=args.max_steps + 1,
    )  # fmt: skip
    episode = json.loads((out / "episode.json").read_text())
    figure = plot_episode_sequence(episode, out / "fig6.png", n_panels=args.panels, eta_trust=policy_eta_trust(model.policy))
    adjacency = np.asarray(episode["adjacency"], dtype=float)
    heard = [float(adjacency[:, :, j].sum(axis=1).astype(bool).mean()) for j in episode["attackers"]]
    print(f"{figure}: {len(adjacency)} steps, {adjacency.sum(axis=(1, 2)).mean():.2f} links per step; share of steps "
          f"on which each attacker was scheduled to someone: {', '.join(f'{h:.2f}' for h in heard) or '-'}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
