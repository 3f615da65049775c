"""Smoke test of `jifem paper --quick` (every study at its quick size; about 40 s on 2 cores)."""

import json

import pytest

from jifem.cli import main


def test_paper_quick_writes_report_results_and_figures(tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["paper", "--quick", "--out", str(out)]) == 0
    report = (out / "report.md").read_text()
    for heading in ("Table 1", "Tables 2-4", "Tables 5-7", "Placement search", "Wing frame"):
        assert heading in report
    results = json.loads((out / "results.json").read_text())
    meta = results["meta"]
    assert meta["x64"] is True and meta["seed"] == 0 and meta["version"]
    assert set(results["robustness"]) == {"A", "B", "C"}
    assert set(results["robustness"]["A"]["C3"]) >= {"worst", "mean", "p95"}
    # Tables 2-4 are `jifem reconstruct`'s numbers (one path)
    assert main(["reconstruct", "--case", "B", "--layout", "C2", "--json"]) == 0
    rec = json.loads(capsys.readouterr().out.splitlines()[-1])
    for d, v in rec["ifem"].items():
        assert abs(results["noise_free"]["B"]["C2"]["ifem"][d] - v) <= 1e-9 * max(1.0, abs(v))
    assert results["noise_free"]["B"]["C2"]["pct"]["v"] == pytest.approx(rec["pct_error"]["v"])
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        assert "matplotlib is not installed" in report
    else:
        pngs = sorted(p.name for p in out.glob("*.png"))
        assert {"deflection_A.png", "layouts.png", "errors_A.png", "wing.png"} <= set(pngs)
        assert all(f"({p})" in report for p in pngs)
