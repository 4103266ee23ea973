# The control of trustcomm_robust_op_learned.yml: the same fine-tune (learner, steps, start) without the defence
# (plain TrustComm), so that what the band and dropout add is told apart from what the fine-tune itself adds.
# Start: the learned-scheduler TrustComm of Intersection-v1 s0 (99.6 % on 500 fresh episodes, RESULTS 1.1).
#
#   trustcomm train -c experiments/robust/trustcomm_finetune_op_learned.yml --env TrustComm/Intersection-v1 --seed 0 --init-from experiments/operating_point/eval/Intersection-v1.trustcomm.s0.learned.model.zip --out runs/robust/plain_op_learned_s0
#   trustcomm evaluate runs/robust/plain_op_learned_s0 --attack worst_case:epsilon=0.5 --attackers 0 --n-episodes 50 --seeds 20 --n-envs 50 --backend batched --out experiments/robust/eval/op_plain_wc05.json
TrustComm/Intersection-v1:
  policy: TrustCommPolicy
  recipe: operating_point_anneal
  backend: batched
  n_timesteps: !!float 2e5
  tom_coef: 0.1
  trust_coef: 0.1
  recon_coef: 0.1
  policy_kwargs: {graph: learned, msg_dim: 16, eta_trust: 0.5}
  env_kwargs:
    config: {attackers: [0]}
