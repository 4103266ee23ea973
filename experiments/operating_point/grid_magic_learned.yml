# magic with the operating-point recipe and the paper's learned Gumbel scheduler (graph: learned, sched_gradient: marginal,
# the default: docs/notes/learned-scheduler.md); grid_magic.yml is the complete-graph variant. Every scenario (`default`).
default:
  policy: MagicPolicy
  recipe: operating_point
  backend: batched
  n_timesteps: !!float 4e6
  policy_kwargs: {graph: learned, msg_dim: 16}
  env_kwargs:
    config: {attackers: [0]}
