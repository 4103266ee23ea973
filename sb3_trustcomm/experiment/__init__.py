"""The application on top of the library: what the ``trustcomm`` command runs (BenchMARL keeps its runner in
``experiment/`` the same way). Nothing below ``sb3_trustcomm.experiment`` is imported by the library packages.

Modules, by job (data flows down the list; this ``__init__`` only documents them):

* :mod:`~sb3_trustcomm.experiment.run_folder`, :mod:`~sb3_trustcomm.experiment.run_resolve`: run folders (lock,
  reuse checks) and resolving a folder / zip to a model and its method;
* :mod:`~sb3_trustcomm.experiment.training`: ``train`` (atomic checkpoints, resume), ``load_model``, ``evaluate_model``;
* :mod:`~sb3_trustcomm.experiment.study`, :mod:`~sb3_trustcomm.experiment.storage`,
  :mod:`~sb3_trustcomm.experiment.tuning`, :mod:`~sb3_trustcomm.experiment.tuning_faults`: Optuna studies (config and
  search spaces; storages, samplers, pruners; objectives and the trial loop; dead-worker handling);
* :mod:`~sb3_trustcomm.experiment.logs`, :mod:`~sb3_trustcomm.experiment.figures`,
  :mod:`~sb3_trustcomm.experiment.report`: reading run logs, figures, the ``report`` command;
* :mod:`~sb3_trustcomm.experiment.render`: annotated episode GIFs; :mod:`~sb3_trustcomm.experiment.demo`: ``make demo``;
* :mod:`~sb3_trustcomm.experiment.zoo`: the rl-baselines3-zoo shim (``python -m sb3_trustcomm.experiment.zoo``);
* :mod:`~sb3_trustcomm.experiment.campaign`: the paper's grid as one resumable study;
* :mod:`~sb3_trustcomm.experiment.cli`: the ``trustcomm`` console script (also ``python -m sb3_trustcomm``).
"""
