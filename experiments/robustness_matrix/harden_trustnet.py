"""Hardening ablation (issue 13, item 4): adversarial fine-tuning of TrustNet on the adaptive attack.

Only TrustNet's parameters change; the encoder, ToM predictor, reconstruction, GAT and heads stay frozen, so the
policy's behaviour on trusted messages is the same and any clean-success change comes from what is now blocked.

    python experiments/robustness_matrix/harden_trustnet.py --run runs/lanemerge/trustcomm_s0 \
        --out runs/robustness_matrix/trustcomm_s0_advtrust --episodes 6 --rounds 2 --epsilons 0.5 1.0

Per round: the ``adaptive_pgd`` attack (agent 0 the attacker, each epsilon) is run against the *current* TrustNet
on the states of ``--episodes`` clean greedy episodes (env seeds 10000+, disjoint from the evaluation seeds); its
sent messages are negatives, every alive sender's clean message a positive (the attacker's own clean message too,
unless ``--no-attacker-positives``: without it, the first version blocked the attacker's clean messages 44 % of the
time, docs/notes/hardening.md), and TrustNet takes ``--train-steps``
Adam steps on the class-balanced BCE plus its original self-supervised corruption loss (so it keeps detecting
random corruption). The next round attacks the fine-tuned TrustNet again (the attack reads it through the view).
Writes ``<out>/model.zip``, ``run.json`` (with a ``hardening`` record) and ``config.yml``; evaluate it with
``run.py --model advtrust=<out>``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import gymnasium as gym
import torch
import torch.nn.functional as F

from sb3_trustcomm.attacks import make_attack
from sb3_trustcomm.comm.losses import trust_bce
from sb3_trustcomm.config import load_config
from sb3_trustcomm.experiment.training import load_model
from sb3_trustcomm.io import atomic_save_model, atomic_write_json, atomic_write_text


def collect_states(model, env, episodes: int, seed0: int = 10_000) -> list[dict]:
    states = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed0 + ep)
        done = False
        while not done:
            states.append(obs)
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, _ = env.step(action)
            done = bool(terminated or truncated)
    return states


def attack_samples(
    policy, states: list[dict], epsilon: float, attacker_positives: bool = True
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """(negative messages, their predictions, positive messages, their predictions), each ``(K, D)``.

    Positives are the clean messages of the alive senders (with ``attacker_positives``, the attacker's included)."""
    policy.set_attack(make_attack("adaptive_pgd", epsilon=epsilon, track_flips=False))
    neg_m, neg_p, pos_m, pos_p = [], [], [], []
    try:
        for obs in states:
            obs_t, _ = policy.obs_to_tensor(obs)
            with torch.no_grad():
                out = policy.comm_forward(obs_t)
            att = policy.comm_obs(obs_t).attacker[0] > 0.5
            alive = out.alive[0] > 0.5
            changed = (out.sent[0] != out.messages[0]).any(dim=-1) & att
            neg_m.append(out.sent[0][changed])
            neg_p.append(out.predicted[0][changed])
            senders = alive if attacker_positives else alive & ~att
            pos_m.append(out.messages[0][senders])
            pos_p.append(out.predicted[0][senders])
    finally:
        policy.set_attack(None)
    return torch.cat(neg_m), torch.cat(neg_p), torch.cat(pos_m), torch.cat(pos_p)


def finetune(net, data, steps: int, lr: float, seed: int) -> dict[str, float]:
    neg_m, neg_p, pos_m, pos_p = data
    trust_net = net.trust_net
    opt = torch.optim.Adam(trust_net.parameters(), lr=lr)
    g = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    for _ in range(steps):
        loss_pos = F.binary_cross_entropy_with_logits(trust_net.logits(pos_m, pos_p), torch.ones(len(pos_m)))
        loss_neg = F.binary_cross_entropy_with_logits(trust_net.logits(neg_m, neg_p), torch.zeros(len(neg_m)))
        idx = torch.randint(0, len(pos_m), (min(256, len(pos_m)),), generator=g)
        corrupted, is_corrupted = net.corruption(pos_m[idx][None], generator=g)
        loss_corr = trust_bce(trust_net(corrupted, pos_p[idx][None]), is_corrupted, torch.ones(1, len(idx)))
        loss = 0.5 * (loss_pos + loss_neg) + loss_corr
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        return {
            "trust_neg": float(trust_net(neg_m, neg_p).mean()),
            "trust_pos": float(trust_net(pos_m, pos_p).mean()),
            "n_neg": len(neg_m),
            "n_pos": len(pos_m),
        }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--run", required=True, help="TrustComm run folder (model.zip, run.json, config.yml)")
    p.add_argument("--out", required=True)
    p.add_argument("--episodes", type=int, default=6)
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--epsilons", nargs="+", type=float, default=[0.5, 1.0])
    p.add_argument("--train-steps", type=int, default=300)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-attacker-positives", dest="attacker_positives", action="store_false",
                   help="leave the attacker's clean messages out of the positives (the first version)")  # fmt: skip
    args = p.parse_args()
    torch.set_num_threads(1)
    run, out = Path(args.run), Path(args.out)
    meta = json.loads((run / "run.json").read_text())
    env_kwargs = load_config(run / "config.yml", meta["env_id"], meta.get("learner")).env_kwargs or {}
    env_kwargs = {**env_kwargs, "config": {**env_kwargs.get("config", {}), "attackers": [0]}}
    model = load_model(run / "model.zip")
    policy = model.policy
    policy.set_training_mode(False)
    env = gym.make(meta["env_id"], **env_kwargs)
    t0 = time.perf_counter()
    states = collect_states(model, env, args.episodes)
    log = []
    for r in range(args.rounds):
        parts = [attack_samples(policy, states, eps, args.attacker_positives) for eps in args.epsilons]
        data = tuple(torch.cat([part[i] for part in parts]) for i in range(4))
        before = {"trust_neg_before": float(policy.mlp_extractor.trust_net(data[0], data[1]).mean().detach())}
        stats = finetune(policy.mlp_extractor, data, args.train_steps, args.lr, args.seed + r)
        log.append({"round": r, **before, **stats})
        print(f"round {r}: {log[-1]} ({time.perf_counter() - t0:.0f}s)", flush=True)
        # saved after every round, so an interrupted run keeps its last finished round
        out.mkdir(parents=True, exist_ok=True)
        atomic_save_model(model, out / "model.zip")
        atomic_write_text(out / "config.yml", (run / "config.yml").read_text())
        meta["hardening"] = {"kind": "adversarial TrustNet fine-tuning on adaptive_pgd", "from": str(run), **vars(args),
                             "rounds_done": r + 1, "states": len(states), "log": log,
                             "wall_s": time.perf_counter() - t0}  # fmt: skip
        atomic_write_json(out / "run.json", meta, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
