"""Evaluation harness: success / return / collisions under a message attack, and trust-score detection quality.

::

    from sb3_trustcomm.evaluation import evaluate, format_table, save_results

    clean = evaluate(model, "TrustComm/Intersection-v1", attack=None, n_episodes=100, seeds=[0, 1, 2])
    pgd = evaluate(model, "TrustComm/Intersection-v1", attack=("pgd", {"epsilon": 0.2}), n_episodes=100, seeds=[0, 1, 2])
    print(format_table([clean, pgd]))
    save_results("results/eval.json", [clean, pgd])

Protocol (deterministic for a given seed list):

* one single env, built once per call (``n_envs=K > 1``: ``K`` envs stepped in lockstep, the policy and the attack
  run on their stacked batch, each episode reset with the same seed; see :mod:`~sb3_trustcomm.evaluation.vectorised`
  for what stays identical); for seed ``s`` (one *block*), episode ``e`` is reset with
  ``env.reset(seed=derive_seed(s, e))``; the attack is reset with ``derive_seed(s, ATTACK_STREAM)`` at the block start
  and ``attack.reset_episode()`` is called at every episode start; with ``deterministic=False`` the global torch RNG
  is seeded with the episode seed (and restored afterwards);
* ``n_episodes`` episodes *per seed*; every metric is computed per block, then reported as mean ± std over the
  blocks (sample std, ``ddof=1``; 0 with a single seed). ``per_seed`` keeps the block values;
* the env gets ``config["attackers"] = n_attackers`` (a count drawn per episode from the env's RNG), also for the
  clean evaluation, so clean and attacked runs play the *same* episodes and the attacker labels exist for the
  detection metrics. Envs that only take attacker indices (the toy ``CommRelayEnv``) get
  :class:`DrawAttackersWrapper` instead. An explicit ``env_kwargs["config"]["attackers"]`` wins over ``n_attackers``;
* the policy's attack is replaced for the duration of the call and restored afterwards (also on error).

Metrics per block:

* ``success_rate``: share of episodes whose last ``info["is_success"]`` is true;
* ``return``: undiscounted sum of the (team) reward; ``episode_length``: steps;
* ``collision_rate``: share of episodes in which any agent had ``info["crashed"]`` true;
* ``attacked_fraction``: ``attack.stats.fraction_attacked`` (steps with an attacker on which the attack acted; PGD's
  ``beta`` rule makes it < 1; so do steps where no one hears the attacker, which ``attacked_fraction_with_victims`` in
  ``per_seed`` leaves out); ``action_flip_rate``: share of victim decisions (receivers of an attacker, on steps with
  an attacker) whose greedy action under the sent messages differs from the clean one (``AttackStats``);
* detection (only for policies exposing per-sender trust ``eta_j``, see :func:`policy_trust_scores`): every step,
  every alive sender that at least one agent hears (``comm_mask``) is one sample with label = true attacker and
  score = ``1 - eta_j``. ``roc_auc`` (Mann-Whitney, ties averaged), and ``precision`` / ``recall`` of the rule
  ``eta_j < eta_trust`` (the policy's blocking rule of eq. 3) for the "attacker" class. Pooled over all blocks.
  In a clean evaluation the labels still mark the would-be attackers, so the AUC is about 0.5 for a sound detector.
* ``comm_stats``: the policy's per-forward statistics pooled over the block's decision steps as ratios of sums
  (:mod:`sb3_trustcomm.comm.stats`, the training log's definition too): ``adjacency_density`` = scheduled pairs /
  in-range pairs; ``attacker_scheduled_share`` = attacked sender-steps (message changed by the attack) on which the
  graph delivered the attacker's message to at least one receiver / all attacked sender-steps (NaN without any).

Modules (data flows down the list; this ``__init__`` only re-exports):

* :mod:`~sb3_trustcomm.evaluation.metrics`: :func:`roc_auc`, :func:`precision_recall`;
* :mod:`~sb3_trustcomm.evaluation.seeding`: :func:`derive_seed`, :data:`ATTACK_STREAM`;
* :mod:`~sb3_trustcomm.evaluation.results`: :class:`EvaluationResult`, :class:`DetectionResult`;
* :mod:`~sb3_trustcomm.evaluation.eval_env`: :func:`make_eval_env`, :class:`DrawAttackersWrapper`;
* :mod:`~sb3_trustcomm.evaluation.policy_access`: :func:`get_policy_attack`, :func:`policy_eta_trust`,
  :func:`policy_trust_scores`;
* :mod:`~sb3_trustcomm.evaluation.vectorised`: seed blocks played ``n_envs`` episodes at a time;
* :mod:`~sb3_trustcomm.evaluation.runner`: :func:`evaluate`, :func:`evaluate_many`;
* :mod:`~sb3_trustcomm.evaluation.storage`: :func:`save_results`, :func:`load_results`;
* :mod:`~sb3_trustcomm.evaluation.table`: :func:`format_table`.
"""

from sb3_trustcomm.evaluation.eval_env import DrawAttackersWrapper, make_eval_env
from sb3_trustcomm.evaluation.eval_env import EnvSpec as EnvSpec
from sb3_trustcomm.evaluation.metrics import precision_recall, roc_auc
from sb3_trustcomm.evaluation.policy_access import get_policy_attack, policy_eta_trust, policy_trust_scores
from sb3_trustcomm.evaluation.results import SUCCESS_KEYS as SUCCESS_KEYS
from sb3_trustcomm.evaluation.results import DetectionResult, EvaluationResult
from sb3_trustcomm.evaluation.results import Results as Results
from sb3_trustcomm.evaluation.results import episode_successes as episode_successes
from sb3_trustcomm.evaluation.results import metric as metric
from sb3_trustcomm.evaluation.runner import evaluate, evaluate_many
from sb3_trustcomm.evaluation.seeding import ATTACK_STREAM, derive_seed
from sb3_trustcomm.evaluation.storage import load_results, save_results
from sb3_trustcomm.evaluation.table import format_table

__all__ = [
    "ATTACK_STREAM",
    "DetectionResult",
    "DrawAttackersWrapper",
    "EvaluationResult",
    "derive_seed",
    "evaluate",
    "evaluate_many",
    "format_table",
    "get_policy_attack",
    "load_results",
    "make_eval_env",
    "policy_eta_trust",
    "policy_trust_scores",
    "precision_recall",
    "roc_auc",
    "save_results",
]
