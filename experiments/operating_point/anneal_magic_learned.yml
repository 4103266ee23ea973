# magic with the learned scheduler, second stage: the operating_point_anneal recipe (operating_point with the learning
# rate decaying 1e-4 -> 0), warm-started by a campaign spec's pretrain.init_from from the first-stage learned-graph model
# (grid_magic_learned.yml); widths 128, one `default` entry.
default:
  policy: MagicPolicy
  recipe: operating_point_anneal
  backend: batched
  n_timesteps: !!float 4e6
  policy_kwargs: {graph: learned, msg_dim: 16}
  env_kwargs:
    config: {attackers: [0]}
