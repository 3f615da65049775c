"""Exactness of the inverse elements against closed-form Timoshenko cantilevers.

The closed form (written here, independent of jifem.forward): a member along x, clamped at x = 0,
with tip forces, a tip torque and polynomial distributed loads. Section forces follow from statics,
section strains from the constitutive law (SPEC section 1), and the displacements by integrating
the strain definitions from the clamp: theta_y = int e2, theta_z = -int e3, v = int (e5 + theta_z),
w = int (e4 - theta_y), u = int e1, theta_x = int e6.
"""

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jifem import paper  # noqa: E402
from jifem.inverse import (build_operator, reconstruct, shape_rows,  # noqa: E402
                           solve_station_strains)
from jifem.sensors import make_sites, strain_row  # noqa: E402
from conftest import (END_LOADS, MAT, SEC, TRANSVERSE, UNIFORM, L, cantilever_field,  # noqa: E402
                      line_frame, scaled_err, station_strains)


ONE, SEVERAL = [0.0, L], [0.0, 150.0, 400.0, L]


@pytest.mark.parametrize("element,n_st,cuts,exact_for", [
    ("end", 6, ONE, [END_LOADS]), ("end", 2, SEVERAL, [END_LOADS]),
    ("distributed", 6, ONE, [UNIFORM]), ("distributed", 3, SEVERAL, [UNIFORM, END_LOADS])])
def test_inverse_reproduces_timoshenko_cantilever(element, n_st, cuts, exact_for):
    """Exact station strains -> nodal and interior displacements to round-off (1e-9 relative),
    one element and several, at the minimum number of stations and more."""
    frame = line_frame(cuts)
    pts = [(0, 0.3 * cuts[1]), (len(cuts) - 2, 0.5 * (cuts[-1] - cuts[-2]))]
    x_pts = [0.3 * cuts[1], 0.5 * (cuts[-1] + cuts[-2])]
    for loads in exact_for:
        strains, disp = cantilever_field(**loads)
        rec = solve_station_strains(frame, station_strains(strains, cuts, n_st), element, points=pts)
        assert scaled_err(rec.nodes, disp(cuts)) < 1e-9
        assert scaled_err(rec.points, disp(x_pts)) < 1e-9
    if element == "end":  # outside its span: a uniform load is not reproduced
        strains, disp = cantilever_field(**UNIFORM)
        rec = solve_station_strains(frame, station_strains(strains, cuts, n_st), element, points=pts)
        assert scaled_err(rec.nodes, disp(cuts)) > 1e-3


@pytest.mark.parametrize("kind", ["end", "distributed"])
def test_strain_rows_are_derivatives_of_shape_functions(kind):
    length, xi = 321.0, 0.37

    @jax.jit
    def rows(xi):
        N, B = shape_rows(kind, xi, length)
        dN = jax.jacfwd(lambda s: shape_rows(kind, s, length)[0])(xi) / length  # d/dx
        want = jnp.stack([dN[0], dN[4], -dN[5], dN[2] + N[4], dN[1] - N[5], dN[3]])
        return B, want, shape_rows(kind, 0.0, length)[0], shape_rows(kind, 1.0, length)[0]

    B, want, N0, N1 = rows(jnp.asarray(xi))
    np.testing.assert_allclose(B, want, atol=1e-12)
    # Nodal interpolation: N at the ends picks the nodal dof.
    np.testing.assert_allclose(N0[:, :12], np.eye(6, 12), atol=1e-12)
    np.testing.assert_allclose(N1[:, :12], np.eye(6, 12, 6), atol=1e-12)
    np.testing.assert_allclose(N0[:, 12:], 0, atol=1e-12)
    np.testing.assert_allclose(N1[:, 12:], 0, atol=1e-12)


def _grating_strains(strains, sites, cuts, nu):
    x_abs = np.asarray(cuts)[np.asarray(sites.member)] + np.asarray(sites.x)
    rows = strain_row(sites.theta, sites.beta, SEC.R, nu)
    return jnp.einsum("sk,sk->s", rows, strains(x_abs))


@pytest.mark.parametrize("layout,loads,cuts", [("C3", END_LOADS, ONE),
                                               ("C4", TRANSVERSE, [0.0, 250.0, L])])
def test_inverse_exact_through_gratings_and_fits(layout, loads, cuts):
    """Grating strains (strain_row) -> section_fits -> elements recover the exact shape."""
    strains, disp = cantilever_field(**loads)
    lengths = np.diff(cuts)
    xs, th, be, mem = [], [], [], []
    for m, Lm in enumerate(lengths):
        s = paper.layout_sites(layout, Lm)
        xs.append(s.x), th.append(s.theta), be.append(s.beta), mem.append(np.full(s.n_sites, m))
    sites = make_sites(np.concatenate(xs), np.concatenate(th), np.concatenate(be),
                       np.concatenate(mem))
    frame = line_frame(cuts)
    op = build_operator(frame, sites, paper.LAYOUT_FORM[layout], points=[(0, 100.0)])
    rec = reconstruct(op, _grating_strains(strains, sites, cuts, MAT.nu))
    assert scaled_err(rec.nodes, disp(cuts)) < 1e-9
    assert scaled_err(rec.points, disp([100.0])) < 1e-9


def test_six_gratings_per_station():
    """Rosettes of 6 gratings at 3 stations (no form assumed) feed the distributed element."""
    strains, disp = cantilever_field(**UNIFORM)
    theta = np.deg2rad([0, 60, 120, 180, 240, 300])
    beta = np.deg2rad([0, 45, 0, 45, 0, 45])
    xs = [100.0, 330.0, 560.0]
    sites = make_sites(np.repeat(xs, 6), np.tile(theta, 3), np.tile(beta, 3))
    op = build_operator(line_frame(ONE), sites, "stations")
    rec = reconstruct(op, _grating_strains(strains, sites, [0.0], MAT.nu))
    assert scaled_err(rec.nodes, disp([0.0, L])) < 1e-9
