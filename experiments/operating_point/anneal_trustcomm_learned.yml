# trustcomm with the learned scheduler, second stage: the operating_point_anneal recipe (operating_point with the learning
# rate decaying 1e-4 -> 0), warm-started by a campaign spec's pretrain.init_from from the first-stage learned-graph model
# (grid_trustcomm_learned.yml); widths 128, one `default` entry.
default:
  policy: TrustCommPolicy
  recipe: operating_point_anneal
  backend: batched
  n_timesteps: !!float 4e6
  tom_coef: 0.1
  trust_coef: 0.1
  recon_coef: 0.1
  policy_kwargs: {graph: learned, msg_dim: 16, eta_trust: 0.5}
  env_kwargs:
    config: {attackers: [0]}
