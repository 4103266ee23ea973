# magic with the operating-point recipe (sb3_trustcomm/config/recipes.py: 64 x 64 rollout, minibatch 1024 x 10 epochs,
# widths 128) on every scenario (one `default` entry; the env id sets the number of agents), complete graph.
default:
  policy: MagicPolicy
  recipe: operating_point
  backend: batched
  n_timesteps: !!float 4e6
  policy_kwargs: {graph: complete, msg_dim: 16}
  env_kwargs:
    config: {attackers: [0]}
