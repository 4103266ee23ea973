"""The standard SB3 + PettingZoo + SuperSuit recipe on a TrustComm scenario: independent PPO learners with shared
parameters (no communication), each agent one "env" of a vectorised env.

python examples/supersuit_ppo.py --scenario intersection --timesteps 20000

`ParallelView(flat=True, pad_dead=True)` is what makes the recipe work: a Box observation (black death and
"MlpPolicy" need one) and agents kept until the episode ends, zeroed once they arrive or crash. See the
`sb3_trustcomm.envs.pettingzoo_env` docstring for why SuperSuit 3.11's black death needs this.
"""

import argparse

import numpy as np
import supersuit as ss
from stable_baselines3 import PPO
from stable_baselines3.common.utils import set_random_seed

from sb3_trustcomm.envs import ParallelView

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--scenario", default="intersection", choices=["intersection", "highway", "merge"])
parser.add_argument("--n-agents", type=int, default=4)
parser.add_argument("--num-vec-envs", type=int, default=2, help="copies of the multi-agent env")
parser.add_argument("--timesteps", type=int, default=20_000, help="agent steps (num_vec_envs * n_agents per env step)")
parser.add_argument("--episodes", type=int, default=5, help="evaluation episodes")
parser.add_argument("--seed", type=int, default=0)
args = parser.parse_args()

env = ParallelView(args.scenario, config={"n_agents": args.n_agents}, flat=True, pad_dead=True)
env = ss.black_death_v3(env)  # a no-op with pad_dead (nobody leaves), kept because the usual recipe has it
venv = ss.pettingzoo_env_to_vec_env_v1(env)  # one gymnasium "env" per agent
venv = ss.concat_vec_envs_v1(venv, args.num_vec_envs, num_cpus=0, base_class="stable_baselines3")
# SuperSuit 3.11's SB3 wrapper has no working seed() (PPO(seed=...) raises AttributeError on ConcatVecEnv.seed):
# seed the inner envs once (later resets continue their seeded generators) and torch / numpy ourselves
venv.venv.reset(seed=args.seed)
set_random_seed(args.seed)

model = PPO("MlpPolicy", venv, n_steps=128, batch_size=256, n_epochs=4, gamma=0.97, verbose=0)
model.learn(args.timesteps)
print(f"trained {model.num_timesteps} agent steps on {venv.num_envs} agent slots")

# evaluation on the plain parallel view: each live agent acts from its own observation with the shared policy
test = ParallelView(args.scenario, config={"n_agents": args.n_agents}, flat=True, pad_dead=True)
successes = []
for episode in range(args.episodes):
    obs, infos = test.reset(seed=10_000 + episode)
    while test.agents:
        batch = np.stack([obs[a] for a in test.agents])
        actions, _ = model.predict(batch, deterministic=True)
        obs, rewards, terminations, truncations, infos = test.step(dict(zip(test.agents, actions.tolist(), strict=True)))
    successes.append(any(i.get("is_success", False) for i in infos.values()))
print(f"success over {args.episodes} episodes: {np.mean(successes):.2f}")
venv.close()
