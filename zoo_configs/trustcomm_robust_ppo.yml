# rl-baselines3-zoo hyperparameters for TrustCommPPO + TrustCommRobustPolicy (method "trustcomm_robust": TrustComm
# whose receivers project every message onto the ToM consistency band m_ToM +- tom_radius, trained with message
# dropout; sb3_trustcomm/policies/robust.py, docs/notes/trustcomm-robust.md). The learner keys are TrustComm's.
#
# Scheme: one file per zoo algorithm "<method>_<learner>" (trustcomm_ppo, magic_ppo, ic3net_ppo, nocomm_ppo,
# trustcomm_a2c), each keyed by env id like the zoo's own hyperparams/*.yml. Run with
#   trustcomm train --method trustcomm_robust --env TrustComm/Intersection-v1          (our CLI, this file by default)
#   python -m sb3_trustcomm.experiment.zoo --algo trustcomm_robust_ppo --env TrustComm/Intersection-v1 -conf zoo_configs/trustcomm_robust_ppo.yml
# Protocol of the paper (Sec. V.B): the attack switches on at timestep 4000 (AttackCallback, at a rollout boundary);
# the attacker agents are set in env_kwargs.config.attackers. The attack itself lives in the callback's kwargs, since
# rl-zoo passes any other top-level key to the algorithm constructor.

# Shared blocks (YAML anchors; rl-zoo reads these files with yaml.safe_load, which resolves them).
_common: &ppo_common
  policy: TrustCommRobustPolicy
  n_envs: 4
  n_steps: 256          # 4 envs x 256 = 1024 steps per rollout: the 4000-step switch lands on step 4096
  batch_size: 256
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  tom_coef: 0.1         # eq. 4, ToM KL
  trust_coef: 0.1       # TrustNet BCE on self-supervised corrupted messages
  recon_coef: 0.1       # f_Rec MSE
  policy_kwargs: &tc_policy
    msg_dim: 16
    eta_trust: 0.5      # block and reconstruct a message when its trust eta_j < eta_trust (eq. 3)
    tom_radius: 0.3     # receivers believe a message at most 0.3 per entry away from the ToM prediction
    message_dropout: 0.2  # training passes block each sender with probability 0.2 (the fallback is trained)
  callback: &pgd_callback
    - sb3_trustcomm.callbacks.AttackCallback:
        start_timestep: 4000
        attack: {name: pgd, epsilon: 0.5, alpha: 0.1, steps: 10, beta: 0.3}

# v1 scenarios (issue 9, the default from now on): same hyperparameters as their v0 entries below, which stay
# for RESULTS.md's commands.

TrustComm/Intersection-v1:
  <<: *ppo_common
  n_timesteps: !!float 2e5
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}

TrustComm/Intersection8-v1:
  <<: *ppo_common
  n_timesteps: !!float 2e5
  env_kwargs:
    config: {n_agents: 8, attackers: [0]}

TrustComm/Highway-v1:
  <<: *ppo_common
  n_timesteps: !!float 2e5
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}

TrustComm/LaneMerge-v1:
  <<: *ppo_common
  n_timesteps: !!float 2e5
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}

# v0 scenarios (RESULTS.md reproducibility).
TrustComm/Intersection-v0:
  <<: *ppo_common
  n_timesteps: !!float 2e5
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}

TrustComm/Intersection8-v0:
  <<: *ppo_common
  n_timesteps: !!float 2e5
  env_kwargs:
    config: {n_agents: 8, attackers: [0]}

TrustComm/Highway-v0:
  <<: *ppo_common
  n_timesteps: !!float 2e5
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}

TrustComm/LaneMerge-v0:
  <<: *ppo_common
  n_timesteps: !!float 2e5
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}

# Toy relay task (seconds to train): smoke tests, CLI and tuning tests.
TrustComm/CommRelay-v0:
  <<: *ppo_common
  n_timesteps: !!float 2e4
  n_envs: 2
  n_steps: 128
  batch_size: 128
  n_epochs: 4
  env_kwargs:
    render_mode: null   # SB3 make_vec_env (used by rl-zoo) asks for rgb_array by default; the toy env has none
    config: {n_agents: 4, attackers: [0]}
  callback:
    - sb3_trustcomm.callbacks.AttackCallback:
        start_timestep: 4000
        attack: {name: pgd, epsilon: 0.5, alpha: 0.1, steps: 5, beta: 0.3}

# LaneMerge-v2 (v1 with a 40 s limit): the LaneMerge-v1 settings.
TrustComm/LaneMerge-v2:
  <<: *ppo_common
  n_timesteps: !!float 2e5
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}

# Highway-v2 (v1 with a 34 s limit): the Highway-v1 settings.
TrustComm/Highway-v2:
  <<: *ppo_common
  n_timesteps: !!float 2e5
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}
