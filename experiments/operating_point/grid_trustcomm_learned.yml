# trustcomm with the operating-point recipe and the paper's learned Gumbel scheduler (graph: learned, sched_gradient: marginal,
# the default: docs/notes/learned-scheduler.md); grid_trustcomm.yml is the complete-graph variant. Every scenario (`default`).
default:
  policy: TrustCommPolicy
  recipe: operating_point
  backend: batched
  n_timesteps: !!float 4e6
  tom_coef: 0.1
  trust_coef: 0.1
  recon_coef: 0.1
  policy_kwargs: {graph: learned, msg_dim: 16, eta_trust: 0.5}
  env_kwargs:
    config: {attackers: [0]}
