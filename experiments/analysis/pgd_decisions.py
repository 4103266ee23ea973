"""Summarise which victim decisions the paper's PGD changes, and which way (the JSONs of pgd_decisions.sh).

Per scenario and method, means over the cells given (one per training seed): greedy success clean, under the paper's
PGD and under the same PGD targeted at FASTER_MAJOR, the collision rate under each and the episode length; the share
of attacked sender-steps on which anyone listened to the attacker (``attacker_scheduled_share``: IC3Net's gate,
MAGIC's / TrustComm's graph); and, over the victim decisions of attacked steps (``flip_pairs`` of the attack's
statistics), how many the attack changed and which way in speed: *up* (to a larger speed step: SLOWER_MAJOR -2 <
SLOWER_MINOR -1 < IDLE, LANE_* 0 < FASTER_MINOR +1 < FASTER_MAJOR +2), *down*, or *lateral* (same step, a lane change
or back). For the targeted attack, the share of victim decisions it sent to FASTER_MAJOR.

    python experiments/analysis/pgd_decisions.py experiments/analysis/pgd_decisions/*.json
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from sb3_trustcomm.envs.actions import ACTIONS

SPEED_STEP = {"FASTER_MINOR": 1, "FASTER_MAJOR": 2, "SLOWER_MINOR": -1, "SLOWER_MAJOR": -2}
TARGET = 1  # FASTER_MAJOR
PAPER = "pgd(epsilon=0.5,alpha=0.1,steps=10,beta=0.3)"
TARGETED = "pgd(epsilon=0.5,alpha=0.1,steps=10,beta=0.3,target_action=1)"


def _step(action: int) -> int:
    return SPEED_STEP.get(ACTIONS[action], 0)


def _pairs(result: dict) -> dict[tuple[int, int], int]:
    total: dict[tuple[int, int], int] = defaultdict(int)
    for block in result.get("per_seed") or []:
        for key, n in ((block.get("attack_stats") or {}).get("flip_pairs") or {}).items():
            a, b = (int(x) for x in key.split("->"))
            total[(a, b)] += int(n)
    return total


def _directions(pairs: dict[tuple[int, int], int]) -> dict[str, float]:
    decided = sum(pairs.values())
    if not decided:
        return {"flipped": float("nan"), "up": float("nan"), "down": float("nan"), "lateral": float("nan")}
    flips = {k: n for k, n in pairs.items() if k[0] != k[1]}
    up = sum(n for (a, b), n in flips.items() if _step(b) > _step(a))
    down = sum(n for (a, b), n in flips.items() if _step(b) < _step(a))
    lateral = sum(flips.values()) - up - down
    return {"flipped": sum(flips.values()) / decided, "up": up / decided, "down": down / decided, "lateral": lateral / decided}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="+", type=Path)
    args = parser.parse_args(argv)
    rows: dict[tuple[str, str], list[dict[str, float]]] = defaultdict(list)
    for path in args.files:
        payload = json.loads(path.read_text())
        by_label = {r["label"]: r for r in payload["results"]}
        missing = [lb for lb in ("clean", PAPER, TARGETED) if lb not in by_label]
        if missing:
            print(f"{path}: no result for {', '.join(missing)} (not written by pgd_decisions.sh)", file=sys.stderr)
            return 2
        paper, targeted = by_label[PAPER], by_label[TARGETED]
        t_pairs = _pairs(targeted)
        decided = sum(t_pairs.values()) or float("nan")
        row = {
            "crash_clean": by_label["clean"]["collision_rate_mean"],
            "crash_pgd": paper["collision_rate_mean"],
            "crash_targeted": targeted["collision_rate_mean"],
            "len_clean": by_label["clean"]["episode_length_mean"] / 100,  # printed x 100 like the rates
            "len_pgd": paper["episode_length_mean"] / 100,
            "clean": by_label["clean"]["success_rate_mean"],
            "pgd": paper["success_rate_mean"],
            "targeted": targeted["success_rate_mean"],
            "listened": (paper.get("comm_stats") or {}).get("attacker_scheduled_share") or float("nan"),
            **_directions(_pairs(paper)),
            "to_target": sum(n for (a, b), n in t_pairs.items() if b == TARGET and a != TARGET) / decided,
            "clean_fast": sum(n for (a, _), n in t_pairs.items() if _step(a) > 0) / decided,
        }
        env = payload["env_id"].split("/")[-1].replace("[batched]", "")
        rows[(env, payload.get("method") or "?")].append(row)
    cols = [("clean", "clean"), ("pgd", "paper's PGD"), ("targeted", "PGD to FASTER_MAJOR"),
            ("crash_clean", "collisions clean"), ("crash_pgd", "paper's PGD"), ("crash_targeted", "to FASTER_MAJOR"),
            ("len_clean", "episode steps clean"), ("len_pgd", "paper's PGD"),
            ("listened", "attacker listened to"), ("flipped", "decisions flipped"), ("up", "flipped to faster"),
            ("down", "to slower"), ("lateral", "lateral"), ("to_target", "targeted: sent to FASTER_MAJOR"),
            ("clean_fast", "clean decision a speed-up")]  # fmt: skip
    print("| scenario | method | cells | " + " | ".join(t for _, t in cols) + " |")
    print("|" + "---|" * (len(cols) + 3))
    for (env, method), cells in sorted(rows.items()):
        vals = [f"{100 * np.nanmean([c[k] for c in cells]):.1f}" for k, _ in cols]
        print(f"| {env} | {method} | {len(cells)} | " + " | ".join(vals) + " |")
    print(
        "\nsuccess and collisions in % of episodes, episode steps in decisions; flips and directions in % of the victim "
        "decisions of attacked steps (paper's PGD); means over the cells"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
