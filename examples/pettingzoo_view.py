"""Random rollout of a TrustComm scenario through its PettingZoo ParallelEnv view.

python examples/pettingzoo_view.py --scenario intersection --episodes 3
"""

import argparse
import time

import numpy as np

from sb3_trustcomm.envs import ParallelView

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--scenario", default="intersection", choices=["intersection", "highway", "merge"])
parser.add_argument("--n-agents", type=int, default=4)
parser.add_argument("--episodes", type=int, default=3)
parser.add_argument("--seed", type=int, default=0)
args = parser.parse_args()

env = ParallelView(args.scenario, config={"n_agents": args.n_agents}, flat=False)
print(f"{args.scenario}: agents {env.possible_agents}, per-agent obs {env.observation_space('agent_0')}")
rng = np.random.default_rng(args.seed)
steps, start = 0, time.perf_counter()
for episode in range(args.episodes):
    obs, infos = env.reset(seed=args.seed + episode)
    team_return, last_infos = 0.0, {}
    while env.agents:
        actions = {agent: int(rng.integers(7)) for agent in env.agents}  # Discrete(7) meta-actions
        obs, rewards, terminations, truncations, infos = env.step(actions)
        team_return += next(iter(rewards.values()))  # shared team reward: every live agent gets the same value
        last_infos.update(infos)
        steps += 1
    arrived = sum(i["arrived"] for i in last_infos.values())
    crashed = sum(i["crashed"] for i in last_infos.values())
    success = any(i.get("is_success", False) for i in last_infos.values())
    print(f"episode {episode}: return {team_return:+.2f}, arrived {arrived}, crashed {crashed}, success {success}")
elapsed = time.perf_counter() - start
print(f"{steps} joint steps in {elapsed:.1f} s ({steps / elapsed:.0f} steps/s), global state {env.state().shape}")
env.close()
