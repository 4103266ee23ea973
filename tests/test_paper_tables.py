"""The RESULTS tables that are computed from shipped files regenerate from them (no campaign run needed)."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "experiments" / "paper" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("spec_name", ["fig5_intersection_v1.yml", "fig5_lanemerge_v2.yml"])
def test_fig5_table_from_the_shipped_retrained_cells(spec_name, monkeypatch):
    monkeypatch.chdir(ROOT)
    spec_path = f"experiments/paper/{spec_name}"
    from sb3_trustcomm.experiment.campaign import load_spec

    spec = load_spec(spec_path)
    if not all((ROOT / spec.retrain["init_from"] / c.slug / "retrain" / "model.zip").is_file() for c in spec.cells()):
        pytest.skip(f"{spec_name}: its re-trained cells are not shipped")
    fig5 = _load("fig5_table")
    [res] = [fig5.collect(spec_path, shipped=True)]
    assert res["missing"] == []
    assert set(res["cells"]) == {"trustcomm_complete", "magic_complete", "ic3net"}
    assert all(len(seeds) == len(spec.seeds) for seeds in res["cells"].values())
    text = fig5.table(res)
    # every method has a clean row with a before, an after and a paired interval
    for method in ("trustcomm_complete", "magic_complete", "ic3net"):
        row = re.search(rf"^\| {method} \| {len(spec.seeds)} \| clean \| ([^|]+) \| ([^|]+) \| ([^|]+) \|", text, re.M)
        assert row and "±" in row.group(1) and "±" in row.group(2) and "[" in row.group(3)
    # adaptive PGD needs TrustNet: n/a for the baselines, a number for TrustComm
    assert re.search(r"^\| magic_complete \| \d \| adaptive_pgd\(epsilon=1.0\) \| n/a", text, re.M)
    assert re.search(r"^\| trustcomm_complete \| \d \| adaptive_pgd\(epsilon=1.0\) \| \d", text, re.M)


def test_table_ii_from_the_shipped_intersection8_cells(monkeypatch, capsys):
    """Table II next to the paper's regenerates from checkpoints/ alone: every shipped method, 1-5 attackers, every
    shipped seed (the spec may name cells not shipped yet: a grown grid)."""
    monkeypatch.chdir(ROOT)
    spec_path = "experiments/paper/table2_intersection8_v1.yml"
    from sb3_trustcomm.experiment.campaign import load_spec

    spec = load_spec(spec_path)
    shipped = [c for c in spec.cells() if (ROOT / "checkpoints" / c.slug / "pretrain" / "eval.json").is_file()]
    if not {"trustcomm_complete", "magic_complete"} <= {c.method for c in shipped}:
        pytest.skip("the Intersection8-v1 cells are not shipped")
    table_ii = _load("table_ii")
    table_ii.main(["--spec", spec_path, "--shipped"])
    text = capsys.readouterr().out
    methods = [m for m in table_ii.ORDER if any(c.method == m for c in shipped)]
    header = re.search(r"^\| attackers \| (.+) \|$", text, re.M).group(1)
    assert [h.split(" (")[0] for h in header.split(" | ")[::2]] == methods  # a column pair per shipped method
    for k in range(1, 6):
        row = re.search(rf"^\| {k} \| (.+) \|$", text, re.M)
        assert row, k
        counts = re.findall(r"\(n=(\d+)\)", row.group(1))
        assert [int(x) for x in counts] == [sum(c.method == m for c in shipped) for m in methods], row  # every seed
    assert "99.2 ± 1.4" in text  # the paper's TrustComm figure for 1 attacker sits beside ours
    clean = re.search(r"^\| 0 \(clean\) \| (.+) \|$", text, re.M).group(1).split(" | ")
    in_paper = table_ii.PAPER_TABLE_II[1]  # the complete-graph variants sit beside the paper's figure; no paper NoComm
    assert clean[1::2] == ["> 99" if table_ii.base_method(m) in in_paper else "-" for m in methods]
    assert re.search(r"^\| 5 \| [+-]\d+\.\d \[", text, re.M)  # TrustComm - MAGIC at 5 attackers, with its interval
