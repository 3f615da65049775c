"""Layout parametrisation, the exact 45-degree slot handling, the criteria registry (jit, vmap,
gradients against finite differences), the search and the command line."""

import json
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)

from jifem import conditioning as base  # noqa: E402
from jifem import paper  # noqa: E402
from jifem.placement import registry  # noqa: E402
from jifem.placement import criteria  # noqa: E402
from jifem.placement import space as lay  # noqa: E402
from jifem.placement.problem import tube_problem  # noqa: E402
from jifem.placement import RefineConfig, SwarmConfig  # noqa: E402
from jifem.placement.search import place  # noqa: E402
from jifem.section_fits import sites_matrix  # noqa: E402
from conftest import json_reference_keys  # noqa: E402
from jifem.sensors import Sites  # noqa: E402

SPACE6 = lay.tube_space(6)
END = registry.make_problem("end")


@pytest.fixture(scope="module")
def robust_problem():
    """One problem per robust criterion: the paper's tube (10 forward elements), tip v and w."""
    tube = tube_problem("end", n_elements=10)
    member = np.zeros(6, np.int32)
    mc = criteria.robust_model(tube, member, jax.random.key(11), estimator="montecarlo",
                               n_draws=8, dofs=("v", "w"))
    ratio = criteria.robust_model(tube, member, dofs=("v", "w"),
                                  baseline=paper.layout_sites("C3"))
    relative = criteria.robust_model(tube, member, dofs=("v", "w"), against="reference")
    return {name: registry.make_problem("end", robust=m) for name, m in
            (("robust", mc), ("robust_ratio", ratio), ("robust_relative", relative))}


def random_z(key, space, n=None):
    lo, up = lay.bounds(space)
    shape = (space.n_dims,) if n is None else (n, space.n_dims)
    return lo + (up - lo) * (0.1 + 0.8 * jax.random.uniform(key, shape))


def test_bounds_are_the_papers():
    lo, up = lay.bounds(SPACE6)
    np.testing.assert_allclose(lo[:6], 0.2 * paper.LENGTH)
    np.testing.assert_allclose(up[:6], 0.8 * paper.LENGTH)
    np.testing.assert_allclose(lo[6:], -np.pi)
    np.testing.assert_allclose(up[6:], np.pi)
    assert lay.tilt_choices(SPACE6).shape == (6, 1)
    betas = np.asarray(lay.choice_betas(SPACE6))
    np.testing.assert_allclose(np.sort(betas, axis=1)[:, -1], np.pi / 4)
    assert np.all(np.sum(betas > 0, axis=1) == 1)


def test_decode_gives_the_paper_layout_at_its_tilt_choice():
    s = paper.layout_sites("C3")
    z = jnp.concatenate([s.x, s.theta])  # the search vector (x mm, theta rad)
    c = 4  # C3 has its 45-degree grating in row 5
    assert int(lay.tilt_choices(SPACE6)[c][0]) == int(np.argmax(np.asarray(s.beta)))
    back = lay.decode(z, SPACE6, c)
    for a, b in ((back.x, s.x), (back.theta, s.theta), (back.beta, s.beta)):
        np.testing.assert_allclose(a, b)
    value = registry.get("gap").value(back, END)
    assert float(value) == pytest.approx(float(base.eig_gap(sites_matrix(
        s, paper.section(), paper.material(), "end"))))


def brute_force_gap(z, m, slot):
    """Independent construction: beta = 0 except row ``slot`` at 45 deg."""
    return float(_brute(jnp.asarray(z), m, slot))


@jax.jit
def _brute_end(z, beta):
    sites = Sites(x=z[:6], theta=z[6:], beta=beta, member=jnp.zeros(6, jnp.int32))
    return base.eig_gap(sites_matrix(sites, paper.section(), paper.material(), "end"))


@jax.jit
def _brute_dist(z, beta):
    sites = Sites(x=z[:8], theta=z[8:], beta=beta, member=jnp.zeros(8, jnp.int32))
    return base.eig_gap(sites_matrix(sites, paper.section(), paper.material(), "distributed"))


def _brute(z, m, slot):
    beta = np.zeros(m)
    beta[slot] = np.pi / 4
    return (_brute_end if m == 6 else _brute_dist)(z, jnp.asarray(beta))


@pytest.mark.parametrize("m", [6, 8])
def test_slot_handling_is_exact_brute_force_over_rows(m):
    space = lay.tube_space(m)
    problem = registry.make_problem("end" if m == 6 else "distributed")
    entry = registry.get("gap")
    objective = jax.jit(lay.make_objective(lambda s: entry.value(s, problem), space, "max"))
    zs = random_z(jax.random.key(m), space, 2)
    for z in zs:
        brute = [brute_force_gap(z, m, s) for s in range(m)]
        assert float(objective(z)) == pytest.approx(-max(brute), rel=1e-9)
        c, v = lay.best_choice(lambda s: entry.value(s, problem), z, space, "max")
        assert int(c) == int(np.argmax(brute))
        assert float(v) == pytest.approx(max(brute), rel=1e-9)
    assert len({round(b, 6) for b in brute}) > 1  # the row does matter for the gap


@pytest.mark.parametrize("name", ["cond", "sigma_min", "logdet"])
def test_order_invariant_criteria_need_one_slot(name):
    entry = registry.get(name)
    assert entry.order_invariant
    z = random_z(jax.random.key(1), SPACE6)
    s3 = lay.decode(z, SPACE6, 3)
    perm = np.array([3, 1, 2, 0, 4, 5])  # swap rows 0 and 3: the tilted grating goes to row 0
    s0 = Sites(x=s3.x[perm], theta=s3.theta[perm], beta=s3.beta[perm], member=s3.member)
    np.testing.assert_allclose(np.asarray(s0.beta), np.asarray(lay.decode(z, SPACE6, 0).beta))
    assert float(entry.value(s0, END)) == pytest.approx(float(entry.value(s3, END)), rel=1e-10)


def test_robust_estimate_is_exactly_row_order_invariant(robust_problem):
    z = random_z(jax.random.key(2), SPACE6)
    s = lay.decode(z, SPACE6, 2)
    perm = np.array([5, 2, 0, 1, 4, 3])
    sp = Sites(x=s.x[perm], theta=s.theta[perm], beta=s.beta[perm], member=s.member)
    f = jax.jit(registry.get("robust").value)
    rp = robust_problem["robust"]
    assert float(f(sp, rp)) == pytest.approx(float(f(s, rp)), rel=1e-10)


def test_free_beta_space_decodes_every_angle_within_its_bounds():
    space = lay.tube_space(6, free_beta=True, beta_bounds_deg=(10.0, 80.0))
    assert space.n_dims == 18 and lay.tilt_choices(space).shape == (1, 0)
    lo, up = lay.bounds(space)
    np.testing.assert_allclose(lo[12:], np.deg2rad(10.0))
    np.testing.assert_allclose(up[12:], np.deg2rad(80.0))
    s = paper.layout_sites("C3")
    z = jnp.concatenate([s.x, s.theta, s.beta])
    back = lay.decode(z, space)
    clipped = np.clip(np.asarray(s.beta), np.deg2rad(10.0), np.deg2rad(80.0))
    for a, b in ((back.x, s.x), (back.theta, s.theta), (back.beta, clipped)):
        np.testing.assert_allclose(a, b)  # a decoded layout never leaves the space
    s = back
    # the spacing still reads x and theta only, not beta
    assert float(lay.min_distance(z, space)) == pytest.approx(
        float(lay.min_distance(z[:12], SPACE6)), rel=1e-12)
    entry = registry.get("cond")
    obj = lay.make_objective(lambda t: entry.value(t, END), space, "min", True)
    assert float(obj(z)) == pytest.approx(float(entry.value(s, END)), rel=1e-10)
    with pytest.raises(ValueError, match="beta bounds"):
        lay.tube_space(6, free_beta=True, beta_bounds_deg=(45.0, 45.0))


def test_min_spacing_makes_stacked_gratings_infeasible():
    space = lay.tube_space(6, min_spacing=5.0)
    z = np.array(random_z(jax.random.key(3), space))
    entry = registry.get("cond")
    obj = lay.make_objective(lambda s: entry.value(s, END), space, "min", False)
    assert np.isfinite(float(obj(jnp.asarray(z)))) == bool(lay.feasible(jnp.asarray(z), space))
    z[1], z[7] = z[0] + 1.0, z[6] + 0.05  # 1 mm and 0.65 mm of arc away
    assert not bool(lay.feasible(jnp.asarray(z), space))
    assert float(obj(jnp.asarray(z))) == np.inf


def _problem(name, robust_problem):
    return robust_problem[name] if name.startswith("robust") else END


@pytest.mark.parametrize("name", sorted(registry.CRITERIA))
def test_registry_api_jit_vmap_and_gradients(name, robust_problem):
    entry = registry.get(name)
    problem = _problem(name, robust_problem)
    assert entry.sense in ("max", "min")
    zs = random_z(jax.random.key(5), SPACE6, 3)
    layouts = [lay.decode(z, SPACE6, 1) for z in zs]
    jitted = jax.jit(entry.value)
    looped = [float(jitted(s, problem)) for s in layouts]
    assert np.all(np.isfinite(looped))
    if not name.startswith("robust"):  # eager op-by-op is slow for the robust criteria
        assert float(entry.value(layouts[0], problem)) == pytest.approx(looped[0], rel=1e-10)
    batched = jax.jit(jax.vmap(lambda z: entry.value(lay.decode(z, SPACE6, 1), problem)))(zs)
    np.testing.assert_allclose(batched, looped, rtol=1e-10)
    # Smoothed variant: same sense, finite gradients that match central differences.
    f = jax.jit(lambda z: entry.smooth(lay.decode(z, SPACE6, 1), problem))
    g = jax.jit(jax.grad(lambda z: entry.smooth(lay.decode(z, SPACE6, 1), problem)))
    z = zs[0]
    grad = np.asarray(g(z))
    assert np.all(np.isfinite(grad))
    scale = np.where(np.arange(12) < 6, 1e-4, 1e-6)  # mm, rad
    fd = np.array([(float(f(z + scale[i] * jnp.eye(12)[i])) - float(f(z - scale[i] * jnp.eye(12)[i])))
                   / (2 * scale[i]) for i in range(12)])
    np.testing.assert_allclose(grad, fd, rtol=2e-4, atol=1e-7 * np.max(np.abs(fd)))


def test_smoothed_variants_track_true_values():
    z = random_z(jax.random.key(6), SPACE6)
    s = lay.decode(z, SPACE6, 0)
    v = {n: float(registry.get(n).value(s, END)) for n in ("gap", "cond", "sigma_min", "logdet")}
    sm = {n: float(registry.get(n).smooth(s, END)) for n in ("gap", "cond", "sigma_min", "logdet")}
    assert v["gap"] - 0.1 * np.log(15) - 1e-6 <= sm["gap"] <= v["gap"] + 1e-6
    assert np.log(v["cond"]) - 1e-9 <= sm["cond"] <= np.log(v["cond"]) + np.log(6) / 8 + 1e-9
    assert sm["sigma_min"] <= v["sigma_min"] + 1e-12
    assert sm["logdet"] == v["logdet"]


def test_place_returns_consistent_best_not_worse_than_swarms():
    res = place(jax.random.key(0), "gap", END, SPACE6, swarm=SwarmConfig(2, 6, 6),
                refine=RefineConfig(steps=4, n_starts=2), threshold=1e9, slot_search=False)
    assert res.value >= res.pso_value
    assert res.history.shape == (2, 6) and np.all(np.diff(res.history, axis=1) >= 0)
    brute = [brute_force_gap(res.z, 6, s) for s in range(6)]
    assert res.value == pytest.approx(max(brute), rel=1e-12)
    assert int(lay.tilt_choices(SPACE6)[res.choice][0]) == int(np.argmax(brute))
    # all 6 slots at every particle, 6 at each start, 4 Adam steps each, 6 at the final layout
    assert res.evaluations == 6 * 6 * 2 * 7 + 2 * 6 + 2 * 4 + 6


def test_a_passed_deadline_stops_after_the_first_chunk_and_skips_the_refinement():
    res = place(jax.random.key(0), "gap", END, SPACE6, swarm=SwarmConfig(2, 6, 10),
                refine=RefineConfig(steps=4, n_starts=2), chunk=2, deadline=0.0)
    assert np.all(res.iterations == 2) and res.history.shape == (2, 2)
    assert np.isfinite(res.value) and res.value >= res.pso_value
    assert res.evaluations == 6 * 2 * 3 + 2 * 6 + 6  # swarms, choices of the starts, final


def test_the_epigraph_polish_in_pieces_under_a_deadline_equals_it_whole():
    from jifem.placement import EpigraphConfig

    kw = dict(swarm=SwarmConfig(2, 6, 4), epigraph=EpigraphConfig(steps=20, n_starts=2))
    whole = place(jax.random.key(1), "gap", END, SPACE6, **kw)
    pieces = place(jax.random.key(1), "gap", END, SPACE6, deadline=1e12, **kw)  # never late
    assert pieces.value == pytest.approx(whole.value, rel=1e-9)
    assert pieces.evaluations == whole.evaluations


def test_cli_place_json(capsys):
    from jifem.cli import main

    rc = main(["place", "--form", "end", "--criterion", "cond", "--swarms", "1", "--particles",
               "4", "--iterations", "3", "--refine-steps", "2", "--report-draws", "0", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == json_reference_keys("jifem place --json")
    assert np.shape(out["layout"]) == (6, 3)
    assert sum(r[2] == 45.0 for r in out["layout"]) == 1
    assert {"gap", "cond", "sigma_min", "logdet"} <= set(out["criteria"])
    assert out["best"] == pytest.approx(out["criteria"]["cond"])
    assert all(0.2 - 1e-9 <= r[0] <= 0.8 + 1e-9 for r in out["layout"])


def test_cli_place_rejects_bad_input(capsys):
    from jifem.cli import main

    assert main(["place", "--criterion", "nope"]) == 2
    assert main(["place", "--form", "end", "--sensors", "7", "--criterion", "gap"]) == 2
    assert "square" in capsys.readouterr().err


def test_sensor_count_rules_per_form_and_criterion():
    assert registry.check_sensor_count("end", None, "gap") == 6
    assert registry.check_sensor_count("distributed", None, "cond") == 8
    assert registry.check_sensor_count("end", 9, "cond") == 9
    with pytest.raises(ValueError, match="at least 8"):
        registry.check_sensor_count("distributed", 7, "cond")
    with pytest.raises(ValueError, match="square"):
        registry.check_sensor_count("end", 7, "gap")
    with pytest.raises(ValueError, match="unknown criterion"):
        registry.check_sensor_count("end", 6, "nope")
    with pytest.raises(ValueError, match="square"):  # the library search checks it too
        place(jax.random.key(0), "gap", END, lay.tube_space(7), swarm=SwarmConfig(1, 2, 1))
    # A non-square A has no gap: evaluate_all leaves it out, keeps the rest.
    s7 = lay.decode(random_z(jax.random.key(4), lay.tube_space(7)), lay.tube_space(7), 0)
    values = registry.evaluate_all(s7, END)
    assert set(values) == {"cond", "sigma_min", "logdet", "d_optimal", "a_optimal", "e_optimal"}
    assert np.all(np.isfinite(list(values.values())))


def _two_peaks(x, a):
    return jnp.stack([1 - (x[0] - a) ** 2 - x[1] ** 2, 1 - x[1] ** 2 - 0.1 * x[0]])


def test_a_round_whose_program_must_compile_is_not_started_when_its_compilation_does_not_fit(
        monkeypatch):
    from jax.tree_util import Partial

    from jifem.optim import maxmin as mm
    from jifem.optim import stored
    from jifem.placement import stages

    monkeypatch.setattr(stored, "_SEEN", set())  # nothing compiled in this process, no store
    pieces = Partial(_two_peaks)
    starts = jnp.array([[0.5, 0.4], [-0.3, 0.2], [0.1, -0.6]])
    lo, hi, periodic = -jnp.ones(2), jnp.ones(2), jnp.zeros(2, bool)
    args = (pieces, starts, jnp.zeros(3), lo, hi, periodic)
    rounds = [(3, 4), (1, 4)]  # the second round: a batch of one, another program
    monkeypatch.setattr(stored, "_estimate", lambda folder, name, key, *default: 0.0)
    stages.epigraph_polish(*args, rounds[:1], "max", deadline=time.perf_counter() + 1e3)
    # round one's programs are compiled now; any other would take 10^6 s to compile
    monkeypatch.setattr(stored, "_estimate", lambda folder, name, key, *default: 1e6)
    cut = stages.epigraph_polish(*args, rounds, "max", deadline=time.perf_counter() + 1e3)
    assert cut.steps == (4, 0)  # round two not started: its compilation would end past the deadline
    whole = stages.epigraph_polish(*args, rounds, "max", mm.MaxMinParams())  # no deadline
    assert whole.steps == (4, 4)
    # a schedule that cannot fit (10^9 steps on three starts in 60 s): its first round ends
    # after one piece, whose pace says so, and the last round's start, the best one, gets the
    # time (no first run recorded: the round's pace is only known after its first piece)
    monkeypatch.setattr(stored, "_estimate", lambda folder, name, key, *default: 0.0)
    monkeypatch.setattr(stages, "recorded_run", lambda thunk: 0.0)
    short = stages.epigraph_polish(*args, [(3, 10 ** 9), (1, 4)], "max",
                                   deadline=time.perf_counter() + 60.0)
    assert short.steps == (stages.DEADLINE_STEPS, 4)
    # a round whose first piece does not fit beside the last round's, which fits alone (a batch
    # of two, never compiled: 10^6 s): skipped at its start, the last round runs
    monkeypatch.setattr(stored, "_estimate", lambda folder, name, key, *default: 1e6)
    skip = stages.epigraph_polish(*args, [(2, 4), (1, 4)], "max",
                                  deadline=time.perf_counter() + 60.0)
    assert skip.steps == (0, 4)
    # before its first piece a round is paced by its program's recorded first run (here 1 s a
    # piece of three starts): 10^6 steps do not fit in 60 s, so it hands on at once
    monkeypatch.setattr(stored, "_estimate", lambda folder, name, key, *default: 0.0)
    monkeypatch.setattr(stages, "recorded_run", lambda thunk: 1.0)
    early = stages.epigraph_polish(*args, [(3, 10 ** 6), (1, 4)], "max",
                                   deadline=time.perf_counter() + 60.0)
    assert early.steps == (0, 4)
    # the pacer itself: the need of the next unit is its pace (with its margin) times its work
    # plus its compilation
    clock = iter([0.0, 1.0, 1.0])
    monkeypatch.setattr(stages.time, "perf_counter", lambda: next(clock))
    monkeypatch.setattr(stages, "compile_seconds", lambda: 0.0)
    stop = stages.pacer(10.0, work=1.0)  # t = 0; one unit of work done by t = 1
    monkeypatch.setattr(stages, "pending", lambda program, within: program())
    need = 5.0 * stages.PACE_MARGIN
    assert not stop(5.0, [lambda: 8.9 - need])  # 1 + need + compilation <= 10
    clock = iter([0.0, 1.0, 1.0])
    stop = stages.pacer(10.0, work=1.0)
    assert stop(5.0, [lambda: 9.1 - need])  # its compilation does not fit


def _toy_ratios(z, model):
    return 1.0 + (z - model) ** 2, jnp.array(True)


_TOY_BUILDS = []


def _toy_model_impl(n):
    _TOY_BUILDS.append(n)
    return jnp.zeros(n)


def _toy_model():  # a set-up value of the store (built at once where no store is set)
    from jifem.optim.stored import stored_value

    return stored_value(_toy_model_impl)(2)


def test_a_deadline_that_fits_no_measurement_decides_only_the_known_first_start(monkeypatch):
    """Injected estimates: every program would take 10^6 s. Nothing is measured and the models
    are never built; the first start (the baseline) keeps its known value, the others none."""
    from jifem.optim import stored
    from jifem.placement import CorrectedConfig, stages

    monkeypatch.setattr(stored, "_SEEN", set())  # nothing compiled in this process, no store
    monkeypatch.setattr(stored, "_RAN", set())
    monkeypatch.setattr(stored, "_estimate", lambda folder, name, key, *default: 1e6)
    model = _toy_model
    _TOY_BUILDS.clear()
    starts = jnp.array([[0.0, 0.0], [0.5, -0.5]])
    args = (_toy_ratios, starts, -jnp.ones(2), jnp.ones(2), jnp.zeros(2))
    cfg = CorrectedConfig(steps=2, rounds=2, candidates=2, draws=8)
    out = stages.polish_and_decide(*args, model, model, cfg, deadline=time.perf_counter() + 1e3,
                                   first_value=1.0)
    assert _TOY_BUILDS == []  # their builds would take 10^6 s too: never built
    assert out.rounds == 0 and np.all(np.isnan(out.polished)) and out.evaluations == 0
    np.testing.assert_array_equal(out.decided, [1.0, np.inf])
    assert out.n_decided == 1
    # the same without the known value: nothing is decided
    out = stages.polish_and_decide(*args, model, model, cfg, deadline=time.perf_counter() + 1e3)
    assert out.n_decided == 0 and np.all(np.isinf(out.decided))
    # estimates that fit: everything runs as without a deadline (the first start measured too)
    monkeypatch.setattr(stored, "_estimate", lambda folder, name, key, *default: 0.0)
    paced = stages.polish_and_decide(*args, model, model, cfg, deadline=time.perf_counter() + 1e3,
                                     first_value=1.0)
    whole = stages.polish_and_decide(*args, jnp.zeros(2), jnp.zeros(2), cfg)
    assert paced.rounds == whole.rounds == 2
    np.testing.assert_allclose(paced.decided[1:], whole.decided[1:], rtol=1e-12)
    assert whole.decided[0] == pytest.approx(1.0) and paced.decided[0] == 1.0
    # a first start that the polish moved is measured, not taken at its start's known value
    off = (_toy_ratios, jnp.array([[0.5, 0.5], [0.5, -0.5]]), *args[2:])
    paced = stages.polish_and_decide(*off, model, model, cfg, deadline=time.perf_counter() + 1e3,
                                     first_value=1.0)
    whole = stages.polish_and_decide(*off, jnp.zeros(2), jnp.zeros(2), cfg)
    assert paced.decided[0] != 1.0
    np.testing.assert_allclose(paced.decided, whole.decided, rtol=1e-12)
    # the measurement ran in this process (nothing to load): its recorded run, here 10^6 s,
    # paces the first decision, which is then not started
    monkeypatch.setattr(stages, "recorded_run", lambda thunk: 1e6)
    late = stages.polish_and_decide(*args, model, model, cfg, deadline=time.perf_counter() + 1e3,
                                    first_value=1.0)
    assert late.n_decided == 1 and np.isinf(late.decided[1])
    # the polish runs but no decision fits (the first unit of each stage asks _late_first):
    # the moved first start falls back to the start itself at its known value
    calls = []
    monkeypatch.setattr(stages, "_late_first", lambda d, unit: calls.append(1) or len(calls) > 1)
    back = stages.polish_and_decide(*off, model, model, cfg, deadline=time.perf_counter() + 1e3,
                                    first_value=1.0)
    assert back.rounds == 2 and back.decided[0] == 1.0 and np.isinf(back.decided[1])
    np.testing.assert_array_equal(back.z[0], off[1][0])


def test_the_gaps_epigraph_steps_start_from_the_presets_best_swarms_one_per_swarm_at_most():
    """The default gap search steps from its best ``starts`` swarm bests, never more than there
    are swarms (a user's ``--swarms 3``), every swarm's where a table has no ``starts``."""
    from jifem.placement import configs as cf
    from jifem.placement import presets

    gap = presets.GAP
    assert cf.from_sizes(gap)["epigraph"].n_starts == gap["starts"] < gap["swarms"]
    assert cf.epigraph_starts(dict(gap, swarms=3)) == 3
    assert cf.epigraph_starts({"swarms": 5}) == 5
    assert presets.sizes("gap", starts=64)["starts"] == 64
    with pytest.raises(ValueError, match="starts must be >= 1"):
        presets.sizes("gap", starts=0)
