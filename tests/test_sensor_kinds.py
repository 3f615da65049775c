"""Displacement and rotation sensors in the inverse functional (docs/sensor-kinds.md): one more
weighted row each of the same least-squares system, on the nodal dof through the shape functions."""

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
