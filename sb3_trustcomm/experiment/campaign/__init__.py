"""Experiment campaigns: the paper's grid as one Optuna study worked on by any number of processes (issue 14).

Modules (data flows down the list):

* :mod:`~sb3_trustcomm.experiment.campaign.spec`: the campaign YAML (:func:`load_spec`, :func:`check_spec`), cells and stages;
* :mod:`~sb3_trustcomm.experiment.campaign.cells`: running one cell's stages, resumable (:func:`run_cell`), the ceiling stop;
* :mod:`~sb3_trustcomm.experiment.campaign.worker`: the study, the per-cell lock, stale-trial retry, ``status``;
* :mod:`~sb3_trustcomm.experiment.campaign.stats`: mean ± std over seeds, bootstrap intervals of differences;
* :mod:`~sb3_trustcomm.experiment.campaign.report`: the tables and figures;
* :mod:`~sb3_trustcomm.experiment.campaign.manifest`: ``checkpoints/manifest.json`` (add a run, verify sha256);
* :mod:`~sb3_trustcomm.experiment.campaign.reproduce`: ``trustcomm reproduce --quick | --full``;
* :mod:`~sb3_trustcomm.experiment.campaign.cli`: the ``campaign``, ``checkpoints`` and ``reproduce`` subcommands.

Application layer: the library (envs, policies, attacks, algorithms) never imports this package.
"""

from sb3_trustcomm.experiment.campaign.spec import STAGES, CampaignSpec, Cell, check_spec, load_spec

__all__ = ["STAGES", "CampaignSpec", "Cell", "check_spec", "load_spec"]
