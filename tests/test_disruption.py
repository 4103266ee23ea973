"""The Fig. 5 disruption of a training curve under attack: hand-computed areas, the cases that break it, and the
run-folder reader."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from sb3_trustcomm.evaluation.metrics import disruption
from sb3_trustcomm.experiment.logs import run_disruption


def test_area_and_mean_change_by_hand():
    # pre-attack rollout at 0.9; then 0.6, 0.9, 1.0 over equal 100-step rollouts
    d = disruption([100, 200, 300, 400], [0.9, 0.6, 0.9, 1.0], [False, True, True, True])
    assert d.pre_level == pytest.approx(0.9)
    assert d.area == pytest.approx(0.3 / 3)  # only the dip counts: (0.3 * 100) / 300
    assert d.mean_change == pytest.approx((-0.3 + 0.0 + 0.1) / 3)
    assert d.lowest == pytest.approx(0.6)
    assert (d.window, d.n_pre) == (300, 1)


def test_a_curve_that_never_dips_has_no_area_but_its_gain_shows():
    d = disruption([10, 20, 30], [0.5, 0.7, 0.8], [False, True, True])
    assert d.area == 0.0 and d.mean_change == pytest.approx(0.25)


def test_uneven_rollouts_weigh_by_the_steps_they_cover():
    # the dip lasts 300 of 400 attacked steps
    d = disruption([100, 400, 500], [1.0, 0.5, 1.0], [False, True, True])
    assert d.area == pytest.approx(0.5 * 300 / 400)


def test_logging_interval_does_not_change_the_area():
    coarse = disruption([100, 300], [0.8, 0.4], [False, True])
    fine = disruption([100, 200, 300], [0.8, 0.4, 0.4], [False, True, True])
    assert coarse.area == pytest.approx(fine.area) and coarse.mean_change == pytest.approx(fine.mean_change)


def test_rollouts_without_a_finished_episode_are_dropped():
    d = disruption([100, 200, 300], [0.8, np.nan, 0.6], [False, True, True])
    assert d.lowest == pytest.approx(0.6) and d.window == 100


@pytest.mark.parametrize(
    ("success", "attacked", "match"),
    [
        ([np.nan, 0.5], [False, True], "before the attack"),
        ([0.5, 0.5], [True, True], "before the attack"),
        ([0.5, np.nan], [False, True], "under attack"),
        ([0.5, 0.5], [False, False], "under attack"),
    ],
)
def test_a_curve_without_both_sides_of_the_switch_is_refused(success, attacked, match):
    with pytest.raises(ValueError, match=match):
        disruption([1, 2], success, attacked)


def test_lengths_must_agree():
    with pytest.raises(ValueError, match="one length"):
        disruption([1, 2, 3], [0.5, 0.5], [False, True])


def _write_progress(folder, rows):
    with open(folder / "progress.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def test_run_folder_reader_uses_the_callbacks_columns(tmp_path):
    rows = [
        {"time/total_timesteps": 4096, "attack/enabled": 0.0, "attack/success_rate": 0.9, "rollout/success_rate": 0.1},
        {"time/total_timesteps": 8192, "attack/enabled": 1.0, "attack/success_rate": 0.7, "rollout/success_rate": 0.1},
    ]
    _write_progress(tmp_path, rows)
    d = run_disruption(tmp_path)
    assert d.pre_level == pytest.approx(0.9) and d.area == pytest.approx(0.2)  # not the mixed rollout/ window


def test_run_folder_without_the_attack_columns_is_refused_by_name(tmp_path):
    _write_progress(tmp_path, [{"time/total_timesteps": 4096, "rollout/success_rate": 0.5}])
    with pytest.raises(ValueError, match=r"attack/enabled, attack/success_rate") as info:
        run_disruption(tmp_path)
    assert str(tmp_path) in str(info.value)


def test_shipped_retraining_curves_give_finite_figures():
    d = run_disruption("checkpoints/TrustComm-Intersection-v1/magic_complete/s0/retrain")
    assert 0.0 <= d.area <= d.pre_level and d.window == 196608


def test_campaign_report_has_the_disruption_table(tmp_path):
    from sb3_trustcomm.experiment.campaign.report import disruption_table, markdown_report

    rows = [
        {"time/total_timesteps": 100, "attack/enabled": 0.0, "attack/success_rate": 1.0},
        {"time/total_timesteps": 200, "attack/enabled": 1.0, "attack/success_rate": 0.5},
    ]
    records = []
    for seed in (0, 1):
        folder = tmp_path / f"s{seed}"
        folder.mkdir()
        _write_progress(folder, rows)
        records.append({"env": "TrustComm/Intersection-v1", "method": "magic", "seed": seed, "stage": "retrain_eval",
                        "results": [], "run_dir": folder, "pretrain": None})  # fmt: skip
    table = disruption_table(records)
    assert "| TrustComm/Intersection-v1 | magic | 2 | 100.0 ± 0.0 | 50.0 ± 0.0 | -50.0 ± 0.0 | 50.0 ± 0.0 |" in table
    assert "## Fig. 5: disruption" in markdown_report(records)
    assert disruption_table(records, include=lambda p: False) == ""
