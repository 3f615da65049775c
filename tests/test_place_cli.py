"""jifem place refuses out-of-range values (never replaces them by a default) and reports progress
on stderr when it is not a terminal (a log file, a batch job)."""

import io

import numpy as np
import pytest

from jifem.cli import main
from jifem.cli import place as cli_place


@pytest.mark.parametrize("flags, message", [
    (["--swarms", "0"], "--swarms must be >= 1, got 0"),
    (["--iterations", "0"], "--iterations must be >= 1, got 0"),
    (["--particles", "0"], "--particles must be >= 1, got 0"),
    (["--refine-steps", "-1"], "--refine-steps must be >= 0, got -1"),
    (["--polish-steps", "-3"], "--polish-steps must be >= 0, got -3"),
    (["--criterion", "robust", "--swarms", "0"], "--swarms must be >= 1, got 0"),
    (["--criterion", "robust", "--draws", "0"], "--draws must be >= 1, got 0"),
    (["--quantile", "1.5"], "--quantile must lie in (0, 1)"),
    (["--tilted", "7"], "--tilted must lie in [0, 6]"),
    (["--min-spacing", "-1"], "--min-spacing must be >= 0 mm"),
    (["--budget", "0"], "--budget must be > 0 s, got 0.0"),
    (["--criterion", "robust", "--rounds", "-1"], "--rounds must be >= 0, got -1"),
    (["--beta", "free", "--beta-bounds", "60,30"], "--beta-bounds must satisfy"),
    (["--beta", "free", "--beta-bounds", "0,100"], "--beta-bounds must satisfy"),
    (["--beta", "free", "--beta-bounds", "x"], "--beta-bounds must be two numbers"),
])
def test_out_of_range_values_are_refused(flags, message, capsys):
    assert main(["place", *flags]) == 2
    err = capsys.readouterr().err
    assert message in err


def test_help_shows_the_robust_defaults_beside_the_gap_defaults(capsys):
    with pytest.raises(SystemExit):
        main(["place", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    d, r = cli_place.DEFAULTS, cli_place.ROBUST_DEFAULTS
    assert f"default {d['swarms']}; robust {r['swarms']}" in out
    assert f"default {d['iterations']}; robust {r['iterations']}" in out
    f = cli_place.FREE_BETA_DEFAULTS
    assert f"robust {r['swarms']}, with --beta free {f['swarms']}" in out


def test_progress_lines_when_stderr_is_not_a_terminal(monkeypatch):
    buf = io.StringIO()  # not a tty
    from jifem.cli import _common

    monkeypatch.setattr(_common.sys, "stderr", buf)
    clock = iter([1.0, 3.0, 7.0, 20.0])  # seconds at each call (LOG_EVERY = 5 s)
    monkeypatch.setattr(_common.time, "perf_counter", lambda: next(clock))
    show = _common.progress_printer(100, 0.0)
    for done in (10, 20, 30, 100):
        show(done, 1.5)
    lines = buf.getvalue().splitlines()
    # the first call, then once LOG_EVERY s have passed, and the last iteration; no "\r"
    assert [ln.split()[2] for ln in lines] == ["10/100", "30/100", "100/100"]
    assert "\r" not in buf.getvalue()


def test_a_tiny_budget_returns_a_layout_and_says_what_it_skipped(capsys):
    """--budget counts from the process's start (long past in a test session): the gap's first
    swarm chunk runs, every later stage is cut, and --json says so under "skipped"."""
    import json

    assert main(["place", "--sensors", "6", "--swarms", "2", "--particles", "4",
                 "--iterations", "12", "--epigraph-steps", "4", "--report-draws", "50",
                 "--budget", "0.01", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["layout"]) == 6 and out["best"] > 0
    assert out["skipped"][0] == "swarm iterations 6-12 of 12"
    assert any(s.startswith("epigraph round 1") for s in out["skipped"])
    assert "report on 50 fresh draws" in out["skipped"] and "robust" not in out["criteria"]


def test_a_tiny_robust_budget_returns_the_baseline(capsys):
    """A deadline long past (the test session's start): no unit runs, not even the swarms'
    first chunk; C3 is returned, its ratio to itself 1 (the layout, not its criteria, which
    a test process may have compiled already)."""
    import json

    assert main(["place", "--criterion", "robust", "--swarms", "1", "--particles", "6",
                 "--iterations", "10", "--rounds", "2", "--refine-steps", "2",
                 "--candidates", "3", "--draws", "100", "--report-draws", "0",
                 "--budget", "0.01", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["layout"]) == 6 and out["best"] == 1.0 and out["evaluations"] == 0
    # before JAX's import (its start-up cannot fit) or after it (no unit fits): the same lines
    assert {"swarm iterations 1-10 of 10 (and the swarms' start)",
            "polish rounds 1-2 of 2 (and its first measurement)"} <= set(out["skipped"])


def test_without_a_budget_the_json_has_no_skipped_field(capsys):
    import json

    assert main(["place", "--sensors", "6", "--swarms", "1", "--particles", "4",
                 "--iterations", "2", "--epigraph-steps", "0", "--report-draws", "0",
                 "--json"]) == 0
    assert "skipped" not in json.loads(capsys.readouterr().out)


def test_a_budget_that_fits_nothing_returns_the_baseline_and_names_what_it_skipped(
        tmp_path, monkeypatch, capsys):
    """Injected estimates: every program and set-up value would take 10^6 s; the command builds
    nothing, returns C3 (its ratio to itself is 1) and lists every stage as skipped."""
    import json

    from jifem import paper
    from jifem.optim import stored

    monkeypatch.setenv("JIFEM_CACHE_DIR", str(tmp_path))  # an empty store
    for table, empty in (("_SEEN", set()), ("_RAN", set()), ("_LOADED", {})):
        monkeypatch.setattr(stored, table, empty)  # nothing compiled in this process either
    monkeypatch.setattr(stored, "_estimate", lambda folder, name, key, *default: 1e6)
    monkeypatch.setattr(cli_place, "process_start", lambda: __import__("time").perf_counter())
    rc = main(["place", "--criterion", "robust", "--baseline", "C3", "--budget", "60",
               "--report-draws", "0", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["best"] == 1.0 and out["evaluations"] == 0 and out["criteria"] == {}
    c3 = sorted(map(tuple, paper.LAYOUTS["C3"]))  # (x/L, theta deg, beta deg)
    np.testing.assert_allclose(sorted(map(tuple, out["layout"])), c3, atol=1e-9)
    text = " | ".join(out["skipped"])
    for stage in ("swarm iterations 1-60 of 60 (and the swarms' start)", "polish rounds 1-4",
                  "the decision", "the layout's criteria"):
        assert stage in text


def test_a_budget_the_recorded_start_up_cannot_fit_answers_before_importing_jax(
        tmp_path, monkeypatch, capsys):
    """Injected records: the start-up took 100 s (one core free); a 5-s budget then returns C3
    at once, as the search would have held it, and names the search skipped."""
    import json

    from jifem.cli import _common
    from jifem.placement import registry

    (tmp_path / _common.STARTUP_FILE).write_text("100.0 0.00 2\n")
    monkeypatch.setenv("JIFEM_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("JIFEM_NO_CACHE", raising=False)
    monkeypatch.setattr(cli_place, "process_start", lambda: __import__("time").perf_counter())
    assert _common.expected_startup(str(tmp_path)) >= 100.0
    rc = main(["place", "--criterion", "robust", "--baseline", "C3", "--budget", "5",
               "--report-draws", "0", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["best"] == 1.0 and out["criteria"] == {} and out["evaluations"] == 0
    assert out["layout"] == [list(map(float, r)) for r in cli_place.paper.LAYOUTS["C3"]]
    assert out["skipped"][0].startswith("the search (JAX's import")
    assert "swarm iterations 1-60 of 60 (and the swarms' start)" in out["skipped"]
    assert out["units"]["best"] == registry.get("robust_ratio").unit
    # a flag out of range is still refused, not answered
    assert main(["place", "--criterion", "robust", "--budget", "5", "--swarms", "0"]) == 2


def test_start_up_records_keep_the_last_few_and_scale_with_the_load(tmp_path, monkeypatch):
    """record_startup keeps only the last STARTUP_RECORDS lines (the file never grows); the
    estimate is their median, each scaled from the share of a core it had to the share now."""
    from jifem.cli import _common

    monkeypatch.setattr(_common.os, "getloadavg", lambda: (1.0, 1.0, 1.0))
    monkeypatch.setattr(_common.os, "cpu_count", lambda: 2)
    for s in range(1, 9):
        _common.record_startup(str(tmp_path), float(s))
    lines = (tmp_path / _common.STARTUP_FILE).read_text().splitlines()
    assert [float(ln.split()[0]) for ln in lines] == [4.0, 5.0, 6.0, 7.0, 8.0]
    assert _common.expected_startup(str(tmp_path)) == 6.0  # a free core then and now
    monkeypatch.setattr(_common.os, "getloadavg", lambda: (8.0, 8.0, 8.0))
    assert _common.expected_startup(str(tmp_path)) == 24.0  # a quarter of a core now
