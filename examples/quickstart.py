"""Quickstart: train TrustCommNet (TrustCommPPO + TrustCommPolicy) on 4-agent Intersection, save, load, evaluate.

CleanRL style: read top to bottom, every hyperparameter right below. The PGD attacker (agent 0) switches on at
timestep 4000 via the AttackCallback, as in the paper's protocol (Sec. V.B). A few minutes on 2 CPU cores with the
defaults; expect a barely trained policy (the paper pretrains to > 99 % success).

    python examples/quickstart.py
    python examples/quickstart.py --timesteps 2048     # smoke run
"""

import argparse

import torch
from stable_baselines3.common.env_util import make_vec_env

from sb3_trustcomm import AttackCallback, TrustCommPPO
from sb3_trustcomm.evaluation import evaluate, format_table

# ---------------------------------------------------------------- hyperparameters
ENV_ID = "TrustComm/Intersection-v1"
ENV_CONFIG = {"n_agents": 4, "attackers": [0]}  # agent 0 sends adversarial messages once the attack is on
N_ENVS = 4
TIMESTEPS = 8192
SEED = 0
PPO_KWARGS = {"n_steps": 256, "batch_size": 256, "n_epochs": 5, "learning_rate": 5e-4, "gamma": 0.99, "ent_coef": 0.01}
AUX_COEFS = {"tom_coef": 0.1, "trust_coef": 0.1, "recon_coef": 0.1}  # ToM KL (eq. 4), TrustNet BCE, f_Rec MSE
POLICY_KWARGS = {"msg_dim": 16, "eta_trust": 0.5}  # messages in (-1, 1)^16; block when trust < eta_trust (eq. 3)
ATTACK = {
    "name": "pgd",
    "epsilon": 0.5,
    "alpha": 0.1,
    "steps": 5,
    "beta": 0.0,
}  # eq. 1-2 (beta 0: short runs are never decisive)
ATTACK_START = 4000  # timestep of the switch (at a rollout boundary: 4 envs x 256 steps -> step 4096)
EVAL_EPISODES = 10
MODEL_PATH = "runs/quickstart_trustcomm.zip"
TORCH_THREADS = 1  # SB3 on small CPUs is ~5x faster with one thread

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--timesteps", type=int, default=TIMESTEPS)
parser.add_argument("--episodes", type=int, default=EVAL_EPISODES)
args = parser.parse_args()
torch.set_num_threads(TORCH_THREADS)

# ---------------------------------------------------------------- train
env = make_vec_env(ENV_ID, n_envs=N_ENVS, seed=SEED, env_kwargs={"config": ENV_CONFIG, "render_mode": None})
model = TrustCommPPO("TrustCommPolicy", env, policy_kwargs=POLICY_KWARGS, seed=SEED, verbose=0, **PPO_KWARGS, **AUX_COEFS)
model.learn(args.timesteps, callback=AttackCallback(ATTACK, start_timestep=ATTACK_START), progress_bar=True)
model.save(MODEL_PATH)
env.close()

# ---------------------------------------------------------------- load (the attack is never saved: it reloads clean)
loaded = TrustCommPPO.load(MODEL_PATH)
assert loaded.policy.attack is None

# ---------------------------------------------------------------- evaluate zero-shot, clean vs attacked (same episodes)
results = [
    evaluate(loaded, ENV_ID, attack=attack, n_episodes=args.episodes, seeds=[1000], env_kwargs={"config": ENV_CONFIG})
    for attack in (None, ATTACK)
]
print(format_table(results))
print(f"model saved to {MODEL_PATH}")
