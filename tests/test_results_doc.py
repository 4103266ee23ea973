"""The generated tables of RESULTS.md and README.md equal what the shipped checkpoints give (results_doc --check)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from sb3_trustcomm.experiment import results_doc

ROOT = Path(__file__).resolve().parents[1]
#: blocks RESULTS.md must carry: Table I of every scenario, Table II, Fig. 5 of every scenario, the worst case
REQUIRED_RESULTS_BLOCKS = {
    "table_i highway_v2",
    "table_i intersection_v1",
    "table_i lanemerge_v2",
    "table_ii table2_intersection8_v1",
    "table_ii_diff table2_intersection8_v1",
    "fig5 fig5_highway_v2",
    "fig5 fig5_intersection_v1",
    "fig5 fig5_lanemerge_v2",
    "worst_case",
}


def _blocks(path: Path) -> set[str]:
    return set(re.findall(r"<!-- generated: ([^>]*?) -->", path.read_text(encoding="utf-8")))


@pytest.fixture
def in_repo(monkeypatch):
    monkeypatch.chdir(ROOT)
    if not (ROOT / "checkpoints" / "manifest.json").is_file():
        pytest.skip("no shipped checkpoints")


def test_results_and_readme_tables_equal_the_regenerated_ones(in_repo, capsys):
    assert REQUIRED_RESULTS_BLOCKS <= _blocks(ROOT / "RESULTS.md")
    assert "headline" in _blocks(ROOT / "README.md")
    rc = results_doc.main(["--check", "RESULTS.md", "README.md"])
    assert rc == 0, (
        "a generated table differs from checkpoints/ (run python -m sb3_trustcomm.experiment.results_doc):\n"
        + capsys.readouterr().err
    )


def test_a_figure_edited_by_hand_is_caught_and_rewritten(in_repo, tmp_path, capsys):
    doc = tmp_path / "RESULTS.md"
    text = (ROOT / "RESULTS.md").read_text(encoding="utf-8")
    block = re.search(r"<!-- generated: table_i lanemerge_v2 -->\n(.*?)<!-- end generated -->", text, re.S)
    row = re.search(r"^\| TrustComm \(complete graph\) \| \d+ \| (\d+\.\d) ", block.group(1), re.M)
    edited = text[: block.start(1) + row.start(1)] + "99.9" + text[block.start(1) + row.end(1) :]
    doc.write_text(edited, encoding="utf-8")
    assert results_doc.main(["--check", str(doc)]) == 1
    assert "table_i lanemerge_v2" in capsys.readouterr().err
    assert doc.read_text(encoding="utf-8") == edited  # --check writes nothing
    assert results_doc.main([str(doc)]) == 0
    assert doc.read_text(encoding="utf-8") == text


@pytest.mark.parametrize(
    "bad, message",
    [
        ("<!-- generated: table_i no_such_spec -->\n<!-- end generated -->\n", "no_such_spec"),
        ("<!-- generated: table_iii lanemerge_v2 -->\n<!-- end generated -->\n", "unknown generated block"),
        ("<!-- generated: headline -->\n| stale |\n", "has no '<!-- end generated -->'"),
    ],
)
def test_a_bad_block_is_refused_by_name_and_no_document_is_written(in_repo, tmp_path, capsys, bad, message):
    good = tmp_path / "a.md"
    stale = "<!-- generated: table_i lanemerge_v2 -->\n| stale |\n<!-- end generated -->\n"
    good.write_text(stale, encoding="utf-8")
    broken = tmp_path / "b.md"
    broken.write_text("text\n" + bad, encoding="utf-8")
    with pytest.raises(SystemExit) as exc:
        results_doc.main([str(good), str(broken)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "b.md" in err
    assert good.read_text(encoding="utf-8") == stale  # rendered first, written only if every block renders


def test_a_missing_document_is_refused(in_repo, tmp_path):
    with pytest.raises(SystemExit):
        results_doc.main([str(tmp_path / "nope.md")])


def _fresh_file(folder, scenario, method, clean_wins, pgd_wins, ceiling, variant="", comm=None):
    from sb3_trustcomm.experiment.results_doc import PAPER_ATTACK

    def result(label, wins):
        return {"label": label, "per_seed": [{"episodes": {"success": wins[:2]}}, {"episodes": {"success": wins[2:]}}],
                "comm_stats": comm}  # fmt: skip

    payload = {"results": [result("clean", clean_wins), result(PAPER_ATTACK, pgd_wins)]}
    tag = f"{scenario}.{method}.s0{variant}"
    (folder / f"{tag}.fresh500.json").write_text(json.dumps(payload))
    (folder / f"{tag}.ceiling.json").write_text(json.dumps(ceiling))
    return folder / tag


def test_operating_point_rows_count_episodes_and_mark_the_target(tmp_path):
    from sb3_trustcomm.evaluation.metrics import wilson_interval
    from sb3_trustcomm.experiment.results_doc import operating_point

    stopped = {"stopped_by": "ceiling", "stopped_at": 1200128, "best": {"timesteps": 1200128, "success": 0.995}}
    _fresh_file(tmp_path, "Intersection-v1", "magic", [True] * 4, [True, False, True, False], stopped)
    _fresh_file(tmp_path, "Intersection8-v1", "ic3net", [True, True, True, False], [False] * 4,
                {"evals": [{"timesteps": 400000, "success": 0.9}]})  # fmt: skip
    table = operating_point(tmp_path)
    low, _ = wilson_interval(4, 4)
    row = f"| Intersection-v1 | MAGIC | 0 | -, - | 1.20e6 (ceiling) | 99.5 % at 1.20e6 | 100.0 % (4/4) | {100 * low:.1f}-"
    assert row in table
    assert "| 50.0 % (2/4) |" in table and "99 %: reached" in table
    # a cell still running, below the 8-agent target of 97 %
    assert "| Intersection8-v1 | IC3Net | 0 | -, - | 0.40e6 (unfinished) | - | 75.0 % (3/4) |" in table
    assert "97 %: not reached" in table
    # NoComm is trained alike and reported at whatever it reaches: no target, even at 100 %
    _fresh_file(tmp_path, "LaneMerge-v2", "nocomm", [True] * 4, [True] * 4, stopped)
    nocomm = next(line for line in operating_point(tmp_path).splitlines() if "| NoComm |" in line)
    assert nocomm.endswith("| none (trained alike) |") and "reached" not in nocomm


def test_operating_point_second_stage_row_names_both_recipes_and_adds_the_steps(tmp_path):
    """A warm-started stage (``<cell>.<variant>`` files, ``run.json`` naming the first stage's model) reads
    ``first -> second`` recipes and ``first + second`` steps; its first stage keeps its own row; comm stats shown."""
    import yaml

    from sb3_trustcomm.experiment.results_doc import operating_point

    entry = {"policy": "TrustCommPolicy", "recipe": "operating_point", "policy_kwargs": {"graph": "complete"}}
    best = {"timesteps": 800000, "success": 0.98}
    first = _fresh_file(tmp_path, "Intersection-v1", "trustcomm", [True] * 4, [True] * 4, {"evals": [best], "best": best})
    Path(f"{first}.config.yml").write_text(yaml.safe_dump({"TrustComm/Intersection-v1": entry}))
    stopped = {"stopped_by": "ceiling", "stopped_at": 100000, "best": {"timesteps": 100000, "success": 0.99}}
    second = _fresh_file(tmp_path, "Intersection-v1", "trustcomm", [True] * 4, [True, True, True, False], stopped,
                         variant=".anneal", comm={"adjacency_density": 0.5, "attacker_scheduled_share": 0.25})  # fmt: skip
    anneal = {**entry, "recipe": "operating_point_anneal"}
    Path(f"{second}.config.yml").write_text(yaml.safe_dump({"TrustComm/Intersection-v1": anneal}))
    Path(f"{second}.run.json").write_text(json.dumps({"init_from": f"{first}.model.zip"}))
    table = operating_point(tmp_path)
    assert "| TrustComm | 0 | operating_point, complete | 0.80e6 (unfinished) | 98.0 % at 0.80e6 |" in table
    row = "| operating_point -> operating_point_anneal, complete | 0.80e6 + 0.10e6 (ceiling) | 99.0 % at 0.10e6 |"
    assert row in table and "| 75.0 % (3/4) |" in table and "| 0.50 | 0.25 |" in table


def test_operating_point_without_files_names_the_folder(tmp_path):
    from sb3_trustcomm.experiment.results_doc import ResultsDocError, operating_point

    with pytest.raises(ResultsDocError, match=str(tmp_path)):
        operating_point(tmp_path)


def test_paired_counts_the_episodes_one_cell_wins_and_refuses_different_episodes(tmp_path, capsys):
    import importlib.util

    spec = importlib.util.spec_from_file_location("paired", "experiments/operating_point/paired.py")
    paired = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(paired)

    def write(name, wins, seeds=(20, 21)):
        half = len(wins) // 2
        blocks = [{"episodes": {"success": wins[:half]}}, {"episodes": {"success": wins[half:]}}]
        path = tmp_path / name
        path.write_text(json.dumps({"seeds": list(seeds), "results": [{"label": "clean", "per_seed": blocks}]}))
        return str(path)

    a = write("a.json", [True, True, False, True])
    b = write("b.json", [True, False, True, False])
    assert paired.main([a, b]) == 0
    assert "a 75.0 %, b 50.0 %; won by a only 2, by b only 1" in capsys.readouterr().out
    for other, says in [(write("c.json", [True] * 4, seeds=(20, 22)), "same episodes"), (a, "no result labelled")]:
        with pytest.raises(SystemExit):
            paired.main([a, other, *(["--label", "pgd"] if other == a else [])])
        assert says in capsys.readouterr().err
