"""Tune TrustCommNet's trust threshold eta_trust (and the learning rate) with Optuna, objective = success under attack.

CleanRL style, top to bottom. Each trial trains on the fast toy relay env with the sampled values, is evaluated under
PGD every ``EVAL_EVERY`` steps (intermediate values feed the MedianPruner), and scores its final success under attack,
guarded by clean success. Results live in an SQLite file: rerun to resume, run twice in parallel to use two workers
(each gets its own sampler seed), watch with ``optuna-dashboard sqlite:///runs/tune_thresholds.db``.
The same study from a YAML file: ``trustcomm tune --study tuning/trustcomm_commrelay.yml``.

    python examples/tune_thresholds.py --trials 6
"""

import argparse
import os

import optuna
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env

from sb3_trustcomm import AttackCallback, TrustCommPPO
from sb3_trustcomm.evaluation import evaluate

# ---------------------------------------------------------------- hyperparameters
ENV_ID = "TrustComm/CommRelay-v0"
ENV_KWARGS = {"config": {"n_agents": 4, "attackers": [0]}, "render_mode": None}
TIMESTEPS = 4096  # per trial
EVAL_EVERY = 1024  # pruning points
EVAL_EPISODES = 5
EVAL_SEEDS = [10_000]
ATTACK = {"name": "pgd", "epsilon": 0.5, "alpha": 0.1, "steps": 3, "beta": 0.0}
ATTACK_START = 1024
MIN_CLEAN_SUCCESS = 0.2  # guard: below it a trial scores (attacked success - 1)
PPO_KWARGS = {"n_steps": 128, "batch_size": 128, "n_epochs": 4, "gamma": 0.9, "tom_coef": 0.1, "trust_coef": 0.1}
STORAGE = "sqlite:///runs/tune_thresholds.db"
STUDY_NAME = "eta-trust-commrelay"
BASE_SEED = 0
TORCH_THREADS = 1

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--trials", type=int, default=6)
parser.add_argument("--timesteps", type=int, default=TIMESTEPS, help="training steps per trial")
parser.add_argument("--worker-id", type=int, default=os.getpid(), help="sampler seed offset (default: the pid)")
args = parser.parse_args()
torch.set_num_threads(TORCH_THREADS)
os.makedirs("runs", exist_ok=True)


def success(model, attack) -> float:
    """Success rate under ``attack`` (None = clean); the harness restores the policy's own attack afterwards."""
    res = evaluate(model, ENV_ID, attack=attack, n_episodes=EVAL_EPISODES, seeds=EVAL_SEEDS, env_kwargs=ENV_KWARGS)
    return res.success_rate_mean


class ReportToTrial(BaseCallback):
    """Every EVAL_EVERY steps (at a rollout end) report success under attack; stop if the pruner says so."""

    def __init__(self, trial: optuna.Trial):
        super().__init__()
        self.trial, self.next_eval, self.pruned = trial, EVAL_EVERY, False

    def _on_step(self) -> bool:
        return not self.pruned

    def _on_rollout_end(self) -> None:
        if self.num_timesteps >= self.next_eval:
            self.next_eval += EVAL_EVERY
            self.trial.report(success(self.model, ATTACK), step=self.num_timesteps)
            self.pruned = self.trial.should_prune()


def objective(trial: optuna.Trial) -> float:
    eta_trust = trial.suggest_float("eta_trust", 0.05, 0.95)
    learning_rate = trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True)
    env = make_vec_env(ENV_ID, n_envs=2, seed=BASE_SEED + trial.number, env_kwargs=ENV_KWARGS)
    model = TrustCommPPO(
        "TrustCommPolicy", env, learning_rate=learning_rate, policy_kwargs={"eta_trust": eta_trust},
        seed=BASE_SEED + trial.number, **PPO_KWARGS,
    )  # fmt: skip
    reporter = ReportToTrial(trial)
    try:
        model.learn(args.timesteps, callback=[AttackCallback(ATTACK, start_timestep=ATTACK_START), reporter])
    finally:
        env.close()
    if reporter.pruned:
        raise optuna.TrialPruned()
    clean, attacked = success(model, None), success(model, ATTACK)
    trial.set_user_attr("clean_success", clean)
    trial.set_user_attr("attacked_success", attacked)
    return attacked if clean >= MIN_CLEAN_SUCCESS else attacked - 1.0


study = optuna.create_study(
    study_name=STUDY_NAME,
    storage=STORAGE,
    load_if_exists=True,  # resumable; a second process joins the same study
    direction="maximize",
    sampler=optuna.samplers.TPESampler(n_startup_trials=4, seed=BASE_SEED + args.worker_id),
    pruner=optuna.pruners.MedianPruner(n_startup_trials=2, n_warmup_steps=EVAL_EVERY),
)
study.optimize(objective, n_trials=args.trials, gc_after_trial=True)
print(f"best eta_trust={study.best_params['eta_trust']:.3f} lr={study.best_params['learning_rate']:.2e} "
      f"-> success under attack {study.best_value:.2f} ({len(study.trials)} trials in {STORAGE})")  # fmt: skip
