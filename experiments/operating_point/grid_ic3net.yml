# ic3net with the operating-point recipe (sb3_trustcomm/config/recipes.py: 64 x 64 rollout, minibatch 1024 x 10 epochs,
# widths 128) on every scenario (one `default` entry; the env id sets the number of agents); IC3Net's own gate decides who talks.
default:
  policy: IC3NetPolicy
  recipe: operating_point
  backend: batched
  n_timesteps: !!float 4e6
  policy_kwargs: {msg_dim: 16}
  env_kwargs:
    config: {attackers: [0]}
