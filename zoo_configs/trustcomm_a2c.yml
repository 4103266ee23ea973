# rl-baselines3-zoo hyperparameters for TrustCommA2C + TrustCommPolicy (zoo algorithm "trustcomm_a2c").
# Same scheme as trustcomm_ppo.yml (one file per "<method>_<learner>", keyed by env id).
#   trustcomm train --method trustcomm --algo a2c --env TrustComm/Intersection-v1
#   python -m sb3_trustcomm.experiment.zoo --algo trustcomm_a2c --env TrustComm/Intersection-v1 -conf zoo_configs/trustcomm_a2c.yml

_common: &a2c_common
  policy: TrustCommPolicy
  n_envs: 8
  n_steps: 8            # 8 envs x 8 = 64 steps per update (A2C: many small updates)
  learning_rate: !!float 7e-4
  gamma: 0.99
  gae_lambda: 1.0
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  tom_coef: 0.1
  trust_coef: 0.1
  recon_coef: 0.1
  policy_kwargs:
    msg_dim: 16
    eta_trust: 0.5
  callback:
    - sb3_trustcomm.callbacks.AttackCallback:
        start_timestep: 4000
        attack: {name: pgd, epsilon: 0.5, alpha: 0.1, steps: 10, beta: 0.3}

# v1 scenarios (issue 9, the default from now on): same hyperparameters as their v0 entries below, which stay
# for RESULTS.md's commands.

TrustComm/Intersection-v1:
  <<: *a2c_common
  n_timesteps: !!float 2e5
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}

TrustComm/Intersection8-v1:
  <<: *a2c_common
  n_timesteps: !!float 2e5
  env_kwargs:
    config: {n_agents: 8, attackers: [0]}

TrustComm/Highway-v1:
  <<: *a2c_common
  n_timesteps: !!float 2e5
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}

TrustComm/LaneMerge-v1:
  <<: *a2c_common
  n_timesteps: !!float 2e5
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}

# v0 scenarios (RESULTS.md reproducibility).
TrustComm/Intersection-v0:
  <<: *a2c_common
  n_timesteps: !!float 2e5
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}

TrustComm/Intersection8-v0:
  <<: *a2c_common
  n_timesteps: !!float 2e5
  env_kwargs:
    config: {n_agents: 8, attackers: [0]}

TrustComm/Highway-v0:
  <<: *a2c_common
  n_timesteps: !!float 2e5
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}

TrustComm/LaneMerge-v0:
  <<: *a2c_common
  n_timesteps: !!float 2e5
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}

TrustComm/CommRelay-v0:
  <<: *a2c_common
  n_timesteps: !!float 2e4
  n_envs: 4
  env_kwargs:
    render_mode: null   # SB3 make_vec_env (used by rl-zoo) asks for rgb_array by default; the toy env has none
    config: {n_agents: 4, attackers: [0]}

# LaneMerge-v2 (v1 with a 40 s limit): the LaneMerge-v1 settings.
TrustComm/LaneMerge-v2:
  <<: *a2c_common
  n_timesteps: !!float 2e5
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}

# Highway-v2 (v1 with a 34 s limit): the Highway-v1 settings.
TrustComm/Highway-v2:
  <<: *a2c_common
  n_timesteps: !!float 2e5
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}
