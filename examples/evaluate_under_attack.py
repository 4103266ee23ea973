"""Evaluate a communication policy clean and under a PGD message attack (paper eq. 1-2), then print the table.

CleanRL style: top to bottom, every hyperparameter right below. Loads ``MODEL_PATH`` if it exists, otherwise trains
a TrustComm policy on the toy relay env for ``TRAIN_TIMESTEPS`` steps and saves it. Measured on the shared 2-core
dev machine: ~3 CPU-minutes in all (training ~2, clean evaluation ~10 s, PGD evaluation ~85 s with K = 10); one run
gave clean success 63 % -> 18 % under PGD (epsilon 0.5, 1 attacker), trust AUC 0.98 under attack.

    python examples/evaluate_under_attack.py
    python examples/evaluate_under_attack.py --timesteps 5000 --episodes 10    # quicker
"""

import argparse
import os

import torch

from sb3_trustcomm.attacks import make_attack
from sb3_trustcomm.envs.toy import CommRelayEnv
from sb3_trustcomm.evaluation import evaluate, format_table, save_results
from sb3_trustcomm.io import atomic_save_model
from sb3_trustcomm.ppo_trustcomm import TrustCommPolicy, TrustCommPPO

# ---------------------------------------------------------------- hyperparameters
ENV = CommRelayEnv  # or a gymnasium id such as "TrustComm/Intersection-v1"
ENV_KWARGS = {"config": {"n_agents": 4, "horizon": 16}}
MODEL_PATH = "runs/example_toy_trustcomm.zip"
RESULTS_PATH = "runs/example_toy_eval.json"
TRAIN_TIMESTEPS = 30_000
SEED = 0
PPO_KWARGS = {"n_steps": 256, "batch_size": 256, "n_epochs": 4, "learning_rate": 1e-3, "gamma": 0.9, "ent_coef": 0.01}
N_EPISODES = 30  # per evaluation seed
EVAL_SEEDS = [0, 1, 2]
N_ATTACKERS = 1  # drawn per episode
PGD = {"epsilon": 0.5, "steps": 10, "beta": 0.0}  # l_inf budget (messages live in (-1, 1)), K, when-to-attack threshold
TORCH_THREADS = 1  # SB3 on small machines is ~5x faster with one thread

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--timesteps", type=int, default=TRAIN_TIMESTEPS)
parser.add_argument("--episodes", type=int, default=N_EPISODES)
parser.add_argument("--model", default=MODEL_PATH)
parser.add_argument("--retrain", action="store_true", help="train even if the model file exists")
args = parser.parse_args()
torch.set_num_threads(TORCH_THREADS)

# ---------------------------------------------------------------- load or train (clean: the attack is off)
if os.path.exists(args.model) and not args.retrain:
    model = TrustCommPPO.load(args.model, device="cpu")
    print(f"loaded {args.model}")
else:
    model = TrustCommPPO(TrustCommPolicy, ENV(**ENV_KWARGS), seed=SEED, device="cpu", **PPO_KWARGS)
    model.learn(args.timesteps, progress_bar=False)
    atomic_save_model(model, args.model)  # note: a saved model always reloads with the attack OFF
    print(f"trained {args.timesteps} steps, saved {args.model}")

# ---------------------------------------------------------------- evaluate: same seeds -> the same episodes
common = {"n_episodes": args.episodes, "seeds": EVAL_SEEDS, "env_kwargs": ENV_KWARGS, "n_attackers": N_ATTACKERS}
clean = evaluate(model, ENV, attack=None, label="clean", **common)
attacked = evaluate(model, ENV, attack=make_attack("pgd", **PGD), label=f"pgd eps={PGD['epsilon']}", **common)

# ---------------------------------------------------------------- report
print(format_table([clean, attacked]))
save_results(RESULTS_PATH, [clean, attacked])
print(f"results: {RESULTS_PATH}")
