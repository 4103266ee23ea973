# magic's base entry for benchmarks/time_to_target.py and the recipe configs: the policy, its auxiliary-loss weights
# and the env, no learner keys (a recipe, sb3_trustcomm/config/recipes.py, supplies them).
default:
  policy: MagicPolicy
  recipe: operating_point
  backend: batched
  n_timesteps: !!float 2e6
  policy_kwargs: {graph: learned, msg_dim: 16}
  env_kwargs:
    config: {attackers: [0]}
