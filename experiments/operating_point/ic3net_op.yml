# IC3Net with the operating-point recipe (sb3_trustcomm/config/recipes.py: minibatch 1024 x 10 epochs, widths 128);
# IC3Net's own gate decides who talks (no graph key).
TrustComm/Intersection-v1:
  policy: IC3NetPolicy
  recipe: operating_point
  backend: batched
  n_timesteps: !!float 4e6
  policy_kwargs: {msg_dim: 16}
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}
