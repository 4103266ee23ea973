# rl-baselines3-zoo hyperparameters for method "magic_complete": magic_ppo.yml with the complete communication graph
# (policy_kwargs.graph: complete, every pair in comm range talks) instead of the paper's learned Gumbel scheduler, the
# config default. An ablation with a method key of its own (sb3_trustcomm.config.GRAPH_VARIANTS), so that tables and
# checkpoint folders never call a complete-graph cell by the paper's name; the settings are magic_ppo.yml's, entry by entry.
#   trustcomm train --method magic_complete --env TrustComm/Intersection-v1          (our CLI, this file by default)
#   python -m sb3_trustcomm.experiment.zoo --algo magic_complete_ppo --env TrustComm/Intersection-v1 -conf zoo_configs/magic_complete_ppo.yml

# Shared blocks (YAML anchors; rl-zoo reads these files with yaml.safe_load, which resolves them).
_common: &ppo_common
  policy: MagicPolicy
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
  tom_coef: 0.0
  trust_coef: 0.0
  recon_coef: 0.0
  policy_kwargs: &magic_policy
    msg_dim: 16
    graph: complete     # the ablation: no learned scheduler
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
