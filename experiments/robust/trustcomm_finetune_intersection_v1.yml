# Control for trustcomm_robust_intersection_v1.yml: the shipped TrustComm Intersection-v1 s0 cell fine-tuned the same
# number of steps with the same learner keys and backend (64 worlds x 64 steps, minibatch 2048, 4 epochs), without the defence (so that a gain is not just more
# training). Commands (from the repository root):
#   trustcomm train -c experiments/robust/trustcomm_finetune_intersection_v1.yml --env TrustComm/Intersection-v1 --seed 0 --init-from checkpoints/TrustComm-Intersection-v1/trustcomm_complete/s0/pretrain/model.zip --out runs/robust/plain_s0
#   trustcomm evaluate runs/robust/plain_s0 --attack worst_case:epsilon=0.5 --attack worst_case:epsilon=1.0 --n-episodes 17 --seeds 20 21 --n-envs 17 --backend batched --out runs/robust/plain_s0_eval.json
TrustComm/Intersection-v1:
  policy: TrustCommPolicy
  backend: batched
  n_timesteps: !!float 2e5
  n_envs: 64
  n_steps: 64
  batch_size: 2048
  n_epochs: 4
  learning_rate: !!float 3e-4
  gamma: 0.97
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  tom_coef: 0.1
  trust_coef: 0.1
  recon_coef: 0.1
  policy_kwargs: {graph: complete, msg_dim: 16, eta_trust: 0.5}
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}
