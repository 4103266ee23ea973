# CommRelay (toy, sb3_trustcomm/envs/toy.py): one random scout per step privately sees a symbol and every agent is
# rewarded for playing it, so the team can only succeed by communicating (no-comm ceiling: accuracy 0.36, success 0).
# Clean training; the attack (agent 0 = attacker) is only attached at evaluation: the zero-shot protocol.
TrustComm/CommRelay-v0:
  policy: MagicPolicy
  n_timesteps: !!float 8192
  n_envs: 2
  n_steps: 128
  batch_size: 128
  n_epochs: 4
  learning_rate: !!float 1e-3
  gamma: 0.0
  ent_coef: 0.01
  policy_kwargs: {msg_dim: 16}
  env_kwargs:
    render_mode: null
    config: {n_agents: 4, attackers: [0]}
