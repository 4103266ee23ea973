# TrustCommRobust at the operating point (docs/notes/trustcomm-robust.md): a fine-tune of the learned-scheduler
# TrustComm of Intersection-v1 s0 (99.6 % on 500 fresh episodes, RESULTS 1.1) with the ToM consistency band and message
# dropout; the learner of the operating_point_anneal recipe (learning rate 1e-4 decaying to 0 over the 2e5 steps), so
# the fine-tune does not undo the pretraining. The band adds no parameter, so the TrustComm weights load as they are.
#   trustcomm train -c experiments/robust/trustcomm_robust_op_learned.yml --env TrustComm/Intersection-v1 --seed 0 --init-from experiments/operating_point/eval/Intersection-v1.trustcomm.s0.learned.model.zip --out runs/robust/robust_op_learned_s0
#   trustcomm evaluate runs/robust/robust_op_learned_s0 --attack worst_case:epsilon=0.5 --attackers 0 --n-episodes 50 --seeds 20 --n-envs 50 --backend batched --out experiments/robust/eval/op_robust_wc05.json
# LaneMerge-v2: the same fine-tune of that scenario's learned-scheduler TrustComm s0 (97.6 % on 500 fresh episodes):
#   trustcomm train -c experiments/robust/trustcomm_robust_op_learned.yml --env TrustComm/LaneMerge-v2 --seed 0 --init-from experiments/operating_point/eval/LaneMerge-v2.trustcomm.s0.learned.model.zip --out runs/robust/robust_op_learned_lanemerge_v2_s0
TrustComm/Intersection-v1: &robust
  policy: TrustCommRobustPolicy
  recipe: operating_point_anneal
  backend: batched
  n_timesteps: !!float 2e5
  tom_coef: 0.1
  trust_coef: 0.1
  recon_coef: 0.1
  policy_kwargs: {graph: learned, msg_dim: 16, eta_trust: 0.5, tom_radius: 0.3, message_dropout: 0.2}
  env_kwargs:
    config: {attackers: [0]}
TrustComm/LaneMerge-v2: *robust
