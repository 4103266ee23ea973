# trustcomm with the operating-point recipe (sb3_trustcomm/config/recipes.py: 64 x 64 rollout, minibatch 1024 x 10 epochs,
# widths 128) on every scenario (one `default` entry; the env id sets the number of agents), complete graph.
default:
  policy: TrustCommPolicy
  recipe: operating_point
  backend: batched
  n_timesteps: !!float 4e6
  tom_coef: 0.1
  trust_coef: 0.1
  recon_coef: 0.1
  policy_kwargs: {graph: complete, msg_dim: 16, eta_trust: 0.5}
  env_kwargs:
    config: {attackers: [0]}
