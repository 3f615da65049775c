"""jifem place refuses out-of-range values (never replaces them by a default) and reports progress
on stderr when it is not a terminal (a log file, a batch job)."""

import io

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


def test_a_tiny_robust_budget_still_decides_the_baseline(capsys):
    import json

    assert main(["place", "--criterion", "robust", "--swarms", "1", "--particles", "6",
                 "--iterations", "10", "--rounds", "2", "--refine-steps", "2",
                 "--candidates", "3", "--draws", "100", "--report-draws", "0",
                 "--budget", "0.01", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["layout"]) == 6 and 0 < out["best"] <= 1.0 + 1e-9  # C3 at worst
    assert out["skipped"][:2] == ["swarm iterations 6-10 of 10",
                                  "polish rounds 1-2 of 2 (and its first measurement)"]
    assert out["skipped"][2].startswith("decision of candidates 3-4 of 4")


def test_without_a_budget_the_json_has_no_skipped_field(capsys):
    import json

    assert main(["place", "--sensors", "6", "--swarms", "1", "--particles", "4",
                 "--iterations", "2", "--epigraph-steps", "0", "--report-draws", "0",
                 "--json"]) == 0
    assert "skipped" not in json.loads(capsys.readouterr().out)
