# TrustComm with the operating-point recipe (sb3_trustcomm/config/recipes.py: minibatch 1024 x 10 epochs, widths
# 128) and the complete graph (G = comm_mask), the recipe that took MAGIC to 99 % (magic_op_complete.yml).
TrustComm/Intersection-v1:
  policy: TrustCommPolicy
  recipe: operating_point
  backend: batched
  n_timesteps: !!float 4e6
  tom_coef: 0.1
  trust_coef: 0.1
  recon_coef: 0.1
  policy_kwargs: {graph: complete, msg_dim: 16, eta_trust: 0.5}
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}
