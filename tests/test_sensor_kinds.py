"""Displacement and rotation sensors in the inverse functional (docs/sensor-kinds.md): one more
weighted row each of the same least-squares system, on the nodal dof through the shape functions."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from jifem import paper
from jifem.inverse import build_operator, reconstruct
from jifem.sensors import make_point_sensors, reading_rows, strain_row
from conftest import END_LOADS, MAT, SEC, L, cantilever_field, line_frame, scaled_err

CUTS = [0.0, 250.0, L]
TIP = dict(tip=(0.0, -100.0, 80.0))


def _layout(cuts):
    xs, th, be, mem = [], [], [], []
    for m, Lm in enumerate(np.diff(cuts)):
        s = paper.layout_sites("C3", Lm)
        xs.append(s.x), th.append(s.theta), be.append(s.beta), mem.append(np.full(s.n_sites, m))
    from jifem.sensors import make_sites
    return make_sites(*(np.concatenate(a) for a in (xs, th, be)), np.concatenate(mem))


def _strains(strains, sites, cuts):
    x_abs = np.asarray(cuts)[np.asarray(sites.member)] + np.asarray(sites.x)
    return jnp.einsum("sk,sk->s", strain_row(sites.theta, sites.beta, SEC.R, MAT.nu),
                      strains(x_abs))


def _readings(sensors, disp, cuts):
    x_abs = np.asarray(cuts)[np.asarray(sensors.member)] + np.asarray(sensors.x)
    return jnp.einsum("pd,pd->p", reading_rows(sensors), disp(x_abs))


SENSORS = dict(kind=["displacement", "rotation", "displacement"], member=[1, 1, 0],
               x=[L - 250.0, 300.0, 120.0], direction=[[0, 0.6, 0.8], [0, 0, 1], [0, -1, 1]],
               sigma=[0.05, 1e-4, 0.02])


@pytest.mark.parametrize("loads", [TIP, END_LOADS])
@pytest.mark.parametrize("solve", ["global", "sequential"])
def test_tip_load_exact_from_strains_alone_and_with_sensors(loads, solve):
    """Noise-free readings: strains alone and strains plus displacement/rotation sensors both give
    the closed-form shape to round-off, and agree."""
    strains, disp = cantilever_field(**loads)
    sites, frame = _layout(CUTS), line_frame(CUTS)
    sensors = make_point_sensors(**SENSORS)
    pts = [(1, 200.0)]
    alone = build_operator(frame, sites, "end", points=pts, solve=solve)
    mixed = build_operator(frame, sites, "end", sensors=sensors, points=pts, solve=solve)
    assert mixed.G.shape == (alone.G.shape[0], sites.n_sites + 3)
    eps = _strains(strains, sites, CUTS)
    r_alone = reconstruct(alone, eps)
    r_mixed = reconstruct(mixed, jnp.concatenate([eps, _readings(sensors, disp, CUTS)]))
    assert scaled_err(r_alone.nodes, disp(CUTS)) < 1e-9
    assert scaled_err(r_mixed.nodes, disp(CUTS)) < 1e-9
    assert scaled_err(r_mixed.points, disp([450.0])) < 1e-9
    assert scaled_err(r_mixed.nodes, r_alone.nodes) < 1e-9


def test_absurd_weight_pins_the_shape_to_the_reading():
    """A displacement reading 1 mm off the truth: with an absurdly small sigma the reconstruction
    passes through it at the sensor; with a realistic sigma it stays near the strains' answer."""
    strains, disp = cantilever_field(**TIP)
    sites, frame = _layout(CUTS), line_frame(CUTS)
    x_s = 300.0  # on member 1, 550 mm from the clamp
    eps = _strains(strains, sites, CUTS)
    true_w = float(disp([550.0])[0, 2])
    got = {}
    for sigma in (1e-9, 10.0):
        sensors = make_point_sensors("displacement", [1], [x_s], [0, 0, 1], sigma)
        op = build_operator(frame, sites, "end", sensors=sensors, points=[(1, x_s)])
        rec = reconstruct(op, jnp.concatenate([eps, jnp.array([true_w + 1.0])]))
        got[sigma] = float(rec.points[0, 2])
    assert abs(got[1e-9] - (true_w + 1.0)) < 1e-6
    assert abs(got[10.0] - true_w) < 0.05
    # The weight follows the noise: a smaller sigma pulls harder.
    assert abs(got[1e-9] - true_w) > abs(got[10.0] - true_w)


def test_sensor_checks_name_the_value():
    with pytest.raises(ValueError, match="unknown sensor kind 'laser'"):
        make_point_sensors("laser", [0], [1.0], [0, 0, 1], 0.05)
    with pytest.raises(ValueError, match="sigma must be > 0"):
        make_point_sensors("displacement", [0], [1.0], [0, 0, 1], 0.0)
    with pytest.raises(ValueError, match="direction is zero"):
        make_point_sensors("rotation", [0], [1.0], [0, 0, 0], 1e-4)
    sensors = make_point_sensors("displacement", [0], [2 * L], [0, 0, 1], 0.05)
    with pytest.raises(ValueError, match="point sensor"):
        build_operator(line_frame([0.0, L]), paper.layout_sites("C3"), "end", sensors=sensors)


# -- uncertainty with mixed kinds -------------------------------------------------------------

MC_DRAWS = 4000  # the std of a std of N draws is 1/sqrt(2N) = 1.1 %: 5 % is > 4 of it


@pytest.fixture(scope="module")
def tube_ref():
    from jifem.paper.reference import cantilever_reference
    return cantilever_reference(20, cases=("A",))


def _tube_setup(ref, sensors):
    from jifem.paper import cantilever_inverse_frame
    from jifem.studies.cantilever import cantilever_setup
    sites = paper.layout_sites("C3")
    op = build_operator(cantilever_inverse_frame(), sites, "end", sensors=sensors)
    return cantilever_setup(ref, "A", sites, "end", G=op.G[-6:], sensors=sensors)


def test_analytic_std_with_mixed_kinds_matches_the_monte_carlo(tube_ref):
    """C3 on the paper's tube under the tip load A, plus a laser reading w at the tip (3 sigma
    = 0.05 mm) and an inclinometer at mid-span: the analytic std of the tip v, w within 5 % of
    a Monte Carlo of the same perturbation model (gratings misplaced and noisy, sensors noisy)."""
    import jax
    from jifem.studies.cantilever import run_robustness
    from jifem.uncertainty import perturbation as pert
    from jifem.uncertainty.measured import setup_std
    sensors = make_point_sensors(["displacement", "rotation"], [0, 0], [L, L / 2],
                                 [[0, 0, 1], [0, 1, 0]], [0.05 / 3, 2e-5])
    setup = _tube_setup(tube_ref, sensors)
    std = np.asarray(setup_std(setup))
    mc = np.asarray(run_robustness(jax.random.key(3), setup, pert.paper_perturbation(),
                                   MC_DRAWS).values).std(axis=0, ddof=1)
    np.testing.assert_allclose(std[1:3], mc[1:3], rtol=0.05)
    # the test can fail: without the sensors the tip w is far less certain
    alone = np.asarray(setup_std(_tube_setup(tube_ref, None)))
    assert std[2] < 0.5 * alone[2]


def test_noise_only_std_with_sensors_is_the_closed_form(tube_ref):
    """sqrt(sum_i G_ki^2 eps_i^2 sigma_n^2 + sum_j G_kj^2 sigma_j^2) over strains and sensors."""
    from jifem.uncertainty.measured import setup_std
    from jifem.uncertainty.sampling import nominal_strains
    sensors = make_point_sensors("displacement", [0], [L], [0, 0, 1], 0.02)
    setup = _tube_setup(tube_ref, sensors)
    G, eps = np.asarray(setup.G), np.asarray(nominal_strains(setup))
    n = eps.size
    want = np.sqrt((G[:, :n] ** 2) @ (eps ** 2) * (0.05 / 3) ** 2 + G[:, n:] ** 2 @ [0.02 ** 2])
    np.testing.assert_allclose(setup_std(setup, uncertainty="noise"), want, rtol=1e-12)


# -- model files and sense --------------------------------------------------------------------

def _model_dict(sensors):
    import pathlib
    import tomllib
    root = pathlib.Path(__file__).resolve().parents[1]
    d = tomllib.loads((root / "examples" / "cantilever" / "model.toml").read_text())
    d["sensors"] = sensors
    return d


LASER = {"name": "laser", "kind": "displacement", "member": 0, "x": 660.0,
         "direction": [0.0, 0.0, 1.0], "sigma": 0.02}


def test_model_file_sensors_round_trip_and_checks(tmp_path):
    from jifem.io.model_file import load_model, parse_model
    from jifem.io.model_writer import write_model
    incl = {"name": "incl", "kind": "rotation", "member": 0, "x": 330.0,
            "direction": [0.0, 1.0, 0.0], "sigma": 1e-4}
    model = parse_model(_model_dict([LASER, incl]))
    assert model.sensor_names == ("laser", "incl")
    assert np.asarray(model.sensors.kind).tolist() == [0, 1]
    write_model(model, tmp_path / "m.toml")
    again = load_model(tmp_path / "m.toml")
    assert again.sensor_names == model.sensor_names
    for f in ("x", "direction", "sigma", "kind", "member"):
        np.testing.assert_array_equal(getattr(again.sensors, f), getattr(model.sensors, f))
    bad = [({"kind": "laser"}, "kind = 'laser' is not one of"),
           ({"direction": [0.0, 0.0, 2.0]}, "direction .* must be a unit vector"),
           ({"sigma": 0.0}, "sigma = 0 mm must be positive"),
           ({"x": 700.0}, "outside member 0"),
           ({"name": "g1"}, "also a grating"),
           ({"sigma_mm": 1.0}, "has no key 'sigma_mm'")]
    for change, msg in bad:
        with pytest.raises(ValueError, match=msg):
            parse_model(_model_dict([dict(LASER, **change)]))
    with pytest.raises(ValueError, match="needs 'direction'"):
        parse_model(_model_dict([{k: v for k, v in LASER.items() if k != "direction"}]))


def test_sense_reads_the_sensor_column(tmp_path):
    """A laser at the tip: sense reads its column (mm), the output is G @ (strains, reading),
    and a reading with a tiny sigma is what the tip w becomes."""
    import csv
    from jifem.io.model_file import load_model, model_operator
    from jifem.io.model_writer import write_model
    from jifem.io.model_file import parse_model
    from jifem.io.strain_csv import sense
    model = parse_model(_model_dict([dict(LASER, sigma=1e-9)]))
    write_model(model, tmp_path / "m.toml")
    eps = [50.73814, 263.13689, -313.87503, 31.711338, 164.46056, 12.684535, 29.02978, -78.468758]
    names = [f"g{i}" for i in range(1, 9)]
    (tmp_path / "s.csv").write_text("laser," + ",".join(names) + "\n"
                                    + "1.25," + ",".join(map(str, eps)) + "\n")
    assert sense(tmp_path / "m.toml", tmp_path / "s.csv", tmp_path / "out.csv",
                 uncertainty="noise") == 1
    with open(tmp_path / "out.csv") as fh:
        row = next(csv.DictReader(fh))
    assert abs(float(row["node1.w"]) - 1.25) < 1e-6
    op = model_operator(load_model(tmp_path / "m.toml"))
    want = np.asarray(op.G) @ np.concatenate([np.asarray(eps) * 1e-6, [1.25]])
    np.testing.assert_allclose(float(row["node1.v"]), want[7], rtol=1e-8)
    assert float(row["node1.w_std"]) < 1e-6  # pinned: the tip w is as certain as the laser
    (tmp_path / "s2.csv").write_text(",".join(names) + "\n" + ",".join(map(str, eps)) + "\n")
    with pytest.raises(ValueError, match=r"missing column\(s\) \['laser'\]"):
        sense(tmp_path / "m.toml", tmp_path / "s2.csv", tmp_path / "out2.csv")


def test_setup_moments_with_sensors_match_the_monte_carlo(tube_ref):
    """The placement's analytic moments (quadrature) with a tip laser: the covariance of the tip
    v, w and the bias against a Monte Carlo of the same setup."""
    import jax
    from jifem.studies.cantilever import run_robustness
    from jifem.uncertainty import perturbation as pert
    from jifem.uncertainty.moments import setup_moments
    sensors = make_point_sensors("displacement", [0], [L], [0, 0.6, 0.8], 0.05 / 3)
    setup = _tube_setup(tube_ref, sensors)
    mom = setup_moments(setup, pert.paper_perturbation())
    err = np.asarray(run_robustness(jax.random.key(5), setup, pert.paper_perturbation(),
                                    MC_DRAWS).values) - np.asarray(setup.reference)
    std = np.sqrt(np.diagonal(np.asarray(mom.cov)))
    np.testing.assert_allclose(std[1:3], err.std(axis=0, ddof=1)[1:3], rtol=0.05)
    assert np.all(np.abs(np.asarray(mom.bias)[1:3] - err.mean(axis=0)[1:3])
                  < 4 * std[1:3] / np.sqrt(MC_DRAWS))


# -- placement over mixed kinds ----------------------------------------------------------------

@pytest.fixture(scope="module")
def doubled_tube():
    """The paper's tube (10 forward elements) under load A and twice load A: one load shape."""
    from jifem.forward.assembly import Loads
    from jifem.paper.structures import cantilever_loads
    from jifem.placement.problem import tube_problem
    from jifem.frame import line_frame as lf
    from jifem.placement.problem import tube_frame
    from jifem.frame import member_properties
    sec, mat = member_properties(tube_frame(), 0)
    fwd = lf(np.linspace(0.0, paper.LENGTH, 11), sec, mat, supports={0: "clamped"})
    a = cantilever_loads(fwd, "A")
    twice = Loads(nodal=2 * jnp.asarray(a.nodal), member_uniform=2 * jnp.asarray(a.member_uniform))
    return tube_problem("end", n_elements=10, loads=[a, twice], load_names=("A", "2A"))


def test_searched_sensor_space_decodes_and_clips():
    """A point sensor adds one coordinate, its x along its member, clipped into its box."""
    from jifem.placement import space as sp
    spec = sp.PointSpec("displacement", (0.0, 0.0, 2.0), 0.01, x_bounds_over_L=(0.5, 1.0))
    space = sp.tube_space(6, point_sensors=[spec])
    assert space.n_dims == 13 and space.sensor_members == (0,)
    lo, hi = (np.asarray(b) for b in sp.bounds(space))
    assert (lo[-1], hi[-1]) == (0.5 * paper.LENGTH, paper.LENGTH)
    z = sp.encode(paper.layout_sites("C3"), space)
    assert float(z[-1]) == 0.75 * paper.LENGTH  # the box's middle without a sensor given
    s = sp.decode_sensors(jnp.asarray(z).at[-1].set(1e4), space)
    assert float(s.x[0]) == paper.LENGTH and np.allclose(s.direction, [[0, 0, 1]])
    with pytest.raises(ValueError, match="point sensor laser: x bounds"):
        sp.tube_space(6, point_sensors=[spec._replace(name="laser", x_bounds_over_L=(0.5, 1.5))])


def test_robust_model_reads_searched_and_fixed_sensors(doubled_tube):
    """A tip laser on w lowers the analytic p95 of w (by a third: the strains outweigh it,
    docs/sensor-kinds.md), more at the tip than at mid-span; its noise does not grow with the
    load (alone, it gives 2A the error of A, not twice it); the same sensor fixed in the problem
    gives the same statistic. (The Monte Carlo of the moments with sensors:
    test_setup_moments_with_sensors_match_the_monte_carlo.)"""
    import jax
    from jifem.placement import criteria as rc, space as sp
    from jifem.uncertainty.perturbation import NO_PERTURBATION
    sites = paper.layout_sites("C3")
    space = sp.tube_space(6, point_sensors=[sp.PointSpec("displacement", (0.0, 0.0, 1.0),
                                                         0.05 / 3)])
    z = jnp.asarray(sp.encode(sites, space))
    kw = dict(dofs=("v", "w"))
    stat = jax.jit(lambda fm: rc.rmsd_statistics(sites, fm)[0])
    alone = np.asarray(stat(rc.robust_model(doubled_tube, [0] * 6, **kw)))
    fm = rc.robust_model(doubled_tube, [0] * 6, sensors=sp.space_sensors(space), **kw)

    def at(x, model=fm):
        return np.asarray(stat(rc.with_sensors(model, sp.decode_sensors(z.at[-1].set(x), space))))

    tip, mid = at(paper.LENGTH), at(0.5 * paper.LENGTH)
    assert tip[0, 1] < 0.8 * alone[0, 1] and tip[0, 1] < mid[0, 1]
    np.testing.assert_allclose(alone[1], 2 * alone[0], rtol=1e-9)
    only = at(paper.LENGTH, dataclasses.replace(fm, perturbation=NO_PERTURBATION))
    assert only[0, 1] > 1e-3 and abs(only[1, 1] - only[0, 1]) < 1e-9 * only[0, 1]
    fixed = doubled_tube._replace(sensors=make_point_sensors("displacement", [0], [paper.LENGTH],
                                                             [0, 0, 1], 0.05 / 3))
    got = np.asarray(stat(rc.robust_model(fixed, [0] * 6, **kw)))
    np.testing.assert_allclose(got, tip, rtol=1e-9)


def test_sensor_request_and_model_problem_with_sensors():
    """--sensors kind:count is parsed or refused with the reason; model_problem keeps a model's
    [[sensors]] as the problem's fixed sensors; the searched ones copy the model's entries."""
    import pathlib
    from jifem.cli._checks import sensor_request
    from jifem.io.model_file import load_model
    from jifem.placement.report import searched_sensors
    assert sensor_request("displacement:1, rotation:2") == {"displacement": 1, "rotation": 2}
    for bad in ("laser:1", "displacement", "displacement:0", "rotation:1,rotation:1"):
        with pytest.raises(ValueError, match="--sensors"):
            sensor_request(bad)
    root = pathlib.Path(__file__).resolve().parents[1]
    model = load_model(root / "examples" / "wing-frame" / "model-spar.toml")
    two = model._replace(sensor_names=("laser", "tilt"), sensors=make_point_sensors(
        ["displacement", "rotation"], [0, 0], [2000.0, 1000.0], [[0, 1, 0], [0, 0, 1]],
        [0.02, 1e-4]))
    rest, moved, names = searched_sensors(two, {"displacement": 1})
    assert names == ("laser",) and rest.sensor_names == ("tilt",)
    assert float(moved.sigma[0]) == 0.02 and float(rest.sensors.x[0]) == 1000.0


# -- observability ---------------------------------------------------------------------------

def test_twist_unread_by_axial_gratings_is_fixed_by_an_inclinometer_only():
    """C3 without its tilted grating (five axial gratings: the end form's twist unread). An
    inclinometer on theta_x at the tip makes the tube observable and the reconstruction of a
    tip load with a torque exact; a laser on w leaves the twist free, and the check names it."""
    from jifem.inverse.observability import check_observable, observability
    from jifem.sensors import make_sites
    strains, disp = cantilever_field(tip=(0.0, -100.0, 80.0), torque=2.0e4)
    c3 = paper.layout_sites("C3")
    axial = np.flatnonzero(np.asarray(c3.beta) == 0)
    sites = make_sites(*(np.asarray(a)[axial] for a in (c3.x, c3.theta, c3.beta)))
    frame = line_frame([0.0, L])
    eps = _strains(strains, sites, [0.0])
    tilt = make_point_sensors("rotation", [0], [L], [1, 0, 0], 1e-4)
    rep = observability(frame, sites, "end", tilt, ("tilt",))
    assert rep.observable and rep.unread == (("e6 (twist)",),)
    assert "node 1 theta_x" in rep.fixed_by["tilt"]
    op = build_operator(frame, sites, "end", sensors=tilt)
    rec = reconstruct(op, jnp.concatenate([eps, _readings(tilt, disp, [0.0])]))
    assert scaled_err(rec.nodes, disp([0.0, L])) < 1e-9
    laser = make_point_sensors("displacement", [0], [L], [0, 0, 1], 0.01)
    rep = observability(frame, sites, "end", laser, ("laser",))
    assert not rep.observable and "node 1 theta_x" in rep.unobserved
    with pytest.raises(ValueError, match=r"e6 \(twist\) unread.*no reading fixes node 1 theta_x"):
        check_observable(rep)
    with pytest.raises(ValueError, match="do not fix what the gratings leave unread"):
        build_operator(frame, sites, "end", sensors=laser)


def test_model_file_refuses_an_unobservable_layout_by_name():
    """The cantilever's model with its seven axial gratings (the tilted one, the only reader of
    the twist, left out): with a laser on w refused naming the twist and the tip's theta_x; with
    an inclinometer on theta_x built, with a warning saying what it fixes."""
    from jifem.io.model_file import model_operator, parse_model
    d = _model_dict([LASER])
    d["gratings"] = [g for g in d["gratings"] if float(g.get("beta", 0.0)) == 0.0]
    with pytest.raises(ValueError, match=r"not observable: .*e6 \(twist\).*node 1 theta_x"):
        model_operator(parse_model(d))
    d["sensors"] = [dict(LASER, name="incl", kind="rotation", direction=[1.0, 0.0, 0.0],
                         sigma=1e-4)]
    with pytest.warns(UserWarning, match="incl fixes node 1 theta_x"):
        op = model_operator(parse_model(d))
    assert op.G.shape == (12, 8)
