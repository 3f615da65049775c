"""Fail-safe placement: criteria at their worst over the loss of any K gratings."""

import jax

jax.config.update("jax_enable_x64", True)

import json  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jifem import paper  # noqa: E402
from jifem.cli import main  # noqa: E402
from jifem.inverse import build_operator, make_plan  # noqa: E402
from jifem.placement import criteria as rc  # noqa: E402
from jifem.placement import registry  # noqa: E402
from jifem.placement.problem import tube_problem  # noqa: E402
from jifem.sensors import Sites  # noqa: E402


def seven():
    """C3 and one more grating (7 for the end form's 6 parameters)."""
    c3 = paper.layout_sites("C3")
    cat = [np.append(np.asarray(getattr(c3, f)), v)
           for f, v in (("x", 400.0), ("theta", 1.0), ("beta", 0.6), ("member", 0))]
    return Sites(x=cat[0], theta=cat[1], beta=cat[2], member=cat[3].astype(int))


def without(sites, j):
    keep = np.arange(sites.x.shape[0]) != j
    return Sites(x=np.asarray(sites.x)[keep], theta=np.asarray(sites.theta)[keep],
                 beta=np.asarray(sites.beta)[keep], member=np.asarray(sites.member)[keep])


@pytest.fixture(scope="module")
def tube():
    return tube_problem("end")


def test_loss_weights():
    w = rc.loss_weights(5, 2)
    assert w.shape == (10, 5) and (w.sum(axis=1) == 3).all()
    assert rc.loss_weights(4, 0).tolist() == [[1.0] * 4]
    with pytest.raises(ValueError, match="cannot lose 4"):
        rc.loss_weights(4, 4)


def test_lost_operators_are_the_operators_without_the_grating(tube):
    s = seven()
    plan = make_plan(tube.inverse, s, "end", points=list(tube.points))
    op = build_operator(tube.inverse, s, "end", points=list(tube.points))
    G = np.asarray(op.G_points).reshape(-1, 7)
    Gs, ok = rc.lost_operators(plan, tube.inverse, s, G, rc.loss_weights(7, 1))
    assert bool(np.all(ok))
    for j in range(7):
        red = build_operator(tube.inverse, without(s, j), "end", points=list(tube.points))
        want = np.asarray(red.G_points).reshape(-1, 6)
        np.testing.assert_allclose(np.delete(np.asarray(Gs[j]), j, axis=1), want, rtol=1e-9,
                                   atol=1e-9 * np.abs(want).max())
        assert np.all(np.asarray(Gs[j])[:, j] == 0.0)
    # C3 alone is a square fit: any loss leaves it unobservable
    c3 = paper.layout_sites("C3")
    plan6 = make_plan(tube.inverse, c3, "end", points=list(tube.points))
    G6 = np.asarray(build_operator(tube.inverse, c3, "end", points=list(tube.points))
                    .G_points).reshape(-1, 6)
    _, ok6 = rc.lost_operators(plan6, tube.inverse, c3, G6, rc.loss_weights(6, 1))
    assert not np.any(np.asarray(ok6))


def test_robust_statistic_is_the_worst_over_each_loss(tube):
    s = seven()
    member = np.zeros(7, np.int32)
    fm = rc.robust_model(tube, member, dofs=("v", "w"), fail_safe=1)
    worst, ok = jax.jit(rc.rmsd_statistics)(s, fm)
    assert bool(ok)
    each = [np.asarray(jax.jit(rc.rmsd_statistics)(
        without(s, j), rc.robust_model(tube, np.zeros(6, np.int32), dofs=("v", "w")))[0])
        for j in range(7)]
    np.testing.assert_allclose(np.asarray(worst), np.max(each, axis=0), rtol=1e-7)
    intact = np.asarray(jax.jit(rc.rmsd_statistics)(
        s, rc.robust_model(tube, member, dofs=("v", "w")))[0])
    assert np.all(np.asarray(worst) >= intact * (1 - 1e-9))
    # a square layout that loses a grating has no answer: an infinite statistic
    c3 = paper.layout_sites("C3")
    fm6 = rc.robust_model(tube, np.zeros(6, np.int32), dofs=("v", "w"), fail_safe=1)
    assert np.isinf(float(jax.jit(rc.error_norm)(c3, fm6)))  # eager: op by op, ~20 s


def test_conditioning_criteria_take_the_worst_loss():
    s = seven()
    p0, p1 = registry.make_problem("end"), registry.make_problem("end", fail_safe=1)
    for name, worst in (("cond", max), ("sigma_min", min), ("logdet", min)):
        f = registry.get(name).value
        each = [float(f(without(s, j), p0)) for j in range(7)]
        assert float(f(s, p1)) == pytest.approx(worst(each), rel=1e-9)
    assert np.isinf(float(registry.get("cond").value(paper.layout_sites("C3"), p1)))


def test_place_cli_fail_safe(capsys):
    assert main(["place", "--criterion", "gap", "--fail-safe", "1"]) != 0
    assert "--fail-safe with --criterion gap" in capsys.readouterr().err
    assert main(["place", "--criterion", "cond", "--sensors", "7", "--fail-safe", "7"]) != 0
    assert "--fail-safe must lie in [0, 6]" in capsys.readouterr().err
    assert main(["place", "--criterion", "cond", "--sensors", "7", "--fail-safe", "1"]) != 0
    assert "losing them leaves every layout unobservable" in capsys.readouterr().err
    assert main(["place", "--criterion", "cond", "--sensors", "7", "--fail-safe", "1",
                 "--tilted", "2", "--swarms", "1", "--particles", "8", "--iterations", "3", "--refine-steps",
                 "0", "--polish-steps", "0", "--epigraph-steps", "0", "--report-draws", "0",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["fail_safe"] == 1 and len(out["layout"]) == 7
    assert np.isfinite(out["best"])
