"""``bench_placement_peers.py --judge``: a layouts file's jifem lines judged as the ladder judges
them (benchmarks/README.md's late layouts are such a record)."""

import json
import pathlib
import sys

import numpy as np
import pytest

from jifem import paper
from jifem.placement import registry
from jifem.sensors import sites_from_degrees

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def peers():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import bench_placement_peers
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    return bench_placement_peers


def test_a_late_layout_is_judged_to_its_gap(peers, tmp_path):
    rows = np.asarray(paper.LAYOUTS["C3"], float)  # x/L, theta deg, beta deg: the paper's C3
    lines = [dict(problem="gap-6", tool="jifem", budget_s=5.0, seconds=9.0, value=None,
                  better="max", seed=0, layout=rows.tolist()),
             dict(problem="gap-6", tool="scipy-de", budget_s=5.0, seconds=None, value=None,
                  better="max", seed=0, layout=None)]
    src, out = tmp_path / "x_layouts.jsonl", tmp_path / "judged.jsonl"
    src.write_text("".join(json.dumps(r) + "\n" for r in lines))
    done = peers.judge_file(str(src), str(out), peer_draws=10, judge_draws=10)
    want = registry.CRITERIA["gap"].value(sites_from_degrees(rows, paper.LENGTH),
                                          registry.make_problem("end"))
    assert len(done) == 1 and done[0]["judged"] == pytest.approx(float(want), rel=1e-9)
    assert abs(done[0]["judged"] - 10.10) < 0.005  # Table 1's C3 (docs/paper.md)
    assert [json.loads(ln) for ln in out.read_text().splitlines()] == done
