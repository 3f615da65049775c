"""The strain-to-shape operator: convergence, batches, global vs sequential, invariance,
transforms and gradients."""

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from numpy.polynomial import Polynomial as Poly  # noqa: E402

from jifem import paper  # noqa: E402
from jifem.frame import make_frame  # noqa: E402
from jifem.inverse import (build_operator, cantilever_tip_operator, default_element,  # noqa: E402
                           inverse_operator, make_plan, reconstruct, solve_station_strains)
from jifem.section_fits import section_strains, shear_ratios, sites_matrix  # noqa: E402
from jifem.inverse.elements import default_stations, element_matrices, strain_weights  # noqa: E402
from jifem.sensors import make_sites, strain_row  # noqa: E402
from conftest import (MAT, SEC, L, cantilever_field, json_reference_keys,  # noqa: E402
                      line_frame)
from jifem.studies.wing import section_sites  # noqa: E402

SPAR = [0.0, 666.0, 1332.0, 1998.0]


def grating_strains(strains, sites, cuts):
    x_abs = np.asarray(cuts)[np.asarray(sites.member)] + np.asarray(sites.x)
    return jnp.einsum("sk,sk->s", strain_row(sites.theta, sites.beta, SEC.R, MAT.nu),
                      strains(x_abs))


@pytest.fixture(scope="module")
def spar():
    frame = line_frame(SPAR)
    sites, _ = section_sites("C4", frame)
    return frame, sites


def test_batch_equals_one_solve_per_sample(spar):
    """G @ eps for a batch equals, per sample, the fit (solve_parameters) followed by its own
    element solve from the station strains."""
    frame, sites = spar
    op = build_operator(frame, sites, "distributed", points=[(1, 300.0)])
    rng = np.random.default_rng(0)
    eps = rng.normal(scale=1e-4, size=(3, sites.n_sites))
    batch = reconstruct(op, eps).nodes  # (4, n_nodes, 6)
    st = default_stations(6)
    m_y, m_z = shear_ratios(SEC, MAT)
    for k in range(eps.shape[0]):
        e_st = []
        for m, Lm in enumerate(np.diff(SPAR)):
            sel = np.flatnonzero(np.asarray(sites.member) == m)
            sub = make_sites(sites.x[sel], sites.theta[sel], sites.beta[sel])
            A = np.asarray(sites_matrix(sub, SEC, MAT, "distributed"))
            p = np.linalg.solve(A, eps[k, sel])  # square: 8 gratings, 8 parameters
            e_st.append(section_strains(p, st * Lm, "distributed", m_y, m_z))
        one = solve_station_strains(frame, jnp.stack(e_st), "distributed").nodes
        np.testing.assert_allclose(batch[k], one, rtol=1e-9, atol=1e-12)


def test_global_equals_sequential_on_a_chain_but_not_with_redundant_supports(spar):
    """On a chain hanging from a clamp (the paper's spar) each member can reach its own
    least-squares optimum whatever its start values (those are a rigid motion, the null space of
    its strains), so the chained solution minimises the global phi too: sequential == global, for
    any data and any element (here random station strains, which no element reproduces). Only
    redundancy (a second support, a closed loop) makes them differ: there the sequential solve
    never uses the strains of a member whose ends are already known."""
    frame, _ = spar
    e = np.random.default_rng(3).normal(scale=1e-5, size=(3, 6, 6))
    both = make_frame(np.asarray(frame.nodes), frame.members, SEC, MAT,
                      supports={0: "clamped", 3: "clamped"})
    for fr, equal in ((frame, True), (both, False)):
        ug = solve_station_strains(fr, e, "end", solve="global").nodes
        us = solve_station_strains(fr, e, "end", solve="sequential").nodes
        diff = float(jnp.abs(ug - us).max()) / float(jnp.abs(ug).max())
        assert (diff < 1e-9) if equal else (diff > 1e-3), diff


def _rotation(a, b, c):
    ca, sa, cb, sb, cc, sc = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(c), np.sin(c)
    rz = np.array([[ca, -sa, 0], [sa, ca, 0], [0, 0, 1]])
    ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    rx = np.array([[1, 0, 0], [0, cc, -sc], [0, sc, cc]])
    return rz @ ry @ rx


def test_rigid_rotation_of_frame_and_sites_rotates_the_answer(spar):
    frame, sites = spar
    Q = _rotation(0.4, -0.7, 1.1)
    nodes = np.asarray(frame.nodes) @ Q.T
    rotated = make_frame(nodes, frame.members, SEC, MAT, orientation=np.asarray(frame.orientation) @ Q.T,
                         supports={0: "clamped"})
    G0 = build_operator(frame, sites, "distributed", points=[(1, 300.0)])
    G1 = build_operator(rotated, sites, "distributed", points=[(1, 300.0)])
    big = np.kron(np.eye(2 * frame.n_nodes), Q)  # rotates every (u, v, w) and (theta) triple
    np.testing.assert_allclose(G1.G, big @ G0.G, rtol=1e-9, atol=1e-9 * float(jnp.abs(G0.G).max()))
    bp = np.kron(np.eye(2), Q)
    np.testing.assert_allclose(G1.G_points[0], bp @ G0.G_points[0], rtol=1e-9,
                               atol=1e-9 * float(jnp.abs(G0.G_points).max()))


@pytest.mark.parametrize("layout", ["C4"])
def test_cantilever_tip_operator_matches_frame_operator_and_jit(layout):
    sites = paper.layout_sites(layout)
    form = paper.LAYOUT_FORM[layout]
    frame = line_frame([0.0, L])
    full = build_operator(frame, sites, form)

    def tip(x, t, b):
        return cantilever_tip_operator(x, t, b, length=L, section=SEC, material=MAT, form=form).G

    jitted = jax.jit(tip)(sites.x, sites.theta, sites.beta)
    np.testing.assert_allclose(jitted, full.G[6:], rtol=1e-10, atol=1e-12 * float(jnp.abs(jitted).max()))
    # jit == no-jit on the element kernel (the eager run of the whole chain is slow to dispatch)
    args = (L, jnp.asarray(default_stations(6)), strain_weights(SEC))
    eager = element_matrices("distributed", *args)
    jitted = jax.jit(element_matrices, static_argnums=0)("distributed", *args)
    for a, b in zip(eager, jitted):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-12 * float(jnp.abs(a).max()))


def test_grad_through_site_coordinates_matches_finite_differences():
    """inverse_operator is a pure function of the site coordinates: the gradient of a
    reconstruction error w.r.t. the nominal (x, theta, beta) is finite and matches central
    differences (the robust placement criterion differentiates it)."""
    sites = paper.layout_sites("C4")
    frame = line_frame([0.0, L])
    plan = make_plan(frame, sites, "distributed")
    strains, disp = cantilever_field(q=(0.0, Poly([0, 0, 0, -1e-8]), 0.0))  # outside the span
    eps = grating_strains(strains, sites, [0.0])  # strains at the true sites
    tip_true = disp([L])[0, 1]

    def loss(z):
        op = inverse_operator(plan, frame, z[0], z[1], z[2])
        return (jnp.dot(op.G[7], eps) - tip_true) ** 2  # tip v

    z0 = jnp.stack([sites.x, sites.theta, sites.beta])
    val, g = jax.jit(jax.value_and_grad(loss))(z0)
    assert np.all(np.isfinite(g)) and float(jnp.abs(g).max()) > 0
    f = jax.jit(loss)
    rng = np.random.default_rng(1)
    for _ in range(2):  # directional derivatives along random directions
        d = jnp.asarray(rng.normal(size=z0.shape)) * jnp.array([[1.0], [1e-2], [1e-2]])
        h = 1e-3
        fd = (f(z0 + h * d) - f(z0 - h * d)) / (2 * h)
        np.testing.assert_allclose(float(jnp.sum(g * d)), float(fd), rtol=1e-5)


def test_errors_are_clear():
    sites = paper.layout_sites("C4")
    with pytest.raises(ValueError, match="rigid-body"):
        free = make_frame([[0, 0, 0], [L, 0, 0]], [[0, 1]], SEC, MAT)  # no support
        build_operator(free, sites, "distributed")
    with pytest.raises(ValueError, match="at least 3 distinct stations"):
        make_plan(line_frame([0.0, L]), sites, "distributed", n_stations=2)
    with pytest.raises(ValueError, match="needs at least 8 gratings"):
        make_plan(line_frame([0.0, L]), paper.layout_sites("C3"), "distributed")
    flat = make_sites(sites.x, sites.theta, jnp.zeros_like(sites.beta))  # every beta = 0
    with pytest.raises(ValueError, match="member 0 cannot be solved"):
        build_operator(line_frame([0.0, L]), flat, "distributed")
    two = make_frame([[0, 0, 0], [L, 0, 0], [2 * L, 0, 0]], [[0, 1], [1, 2]], SEC, MAT,
                     supports={2: "pinned"})
    with pytest.raises(ValueError, match="rigid-body"):  # hangs from a pin
        build_operator(two, section_sites("C4", two)[0], "distributed", solve="sequential")
    with pytest.raises(ValueError, match="unknown solve"):
        make_plan(line_frame([0.0, L]), sites, "distributed", solve="both")


def test_default_element_is_one_rule_for_all_and_per_member():
    """make_plan's element when none is given is default_element's: a stations member with 2
    stations gets the end element, with 3 the distributed one; None per member means the same."""
    assert [default_element(f) for f in ("end", "distributed")] == ["end", "distributed"]
    assert [default_element("stations", n) for n in (2, 3)] == ["end", "distributed"]
    c4 = paper.layout_sites("C4")
    theta = np.linspace(0.0, 2 * np.pi, 6, endpoint=False)
    beta = np.array([0.0, 0.7, -0.7, 0.0, 0.4, -0.4])
    x0 = np.repeat([100.0, 300.0], 6)  # two stations of six gratings on member 0
    sites = make_sites(np.concatenate([x0, c4.x]), np.concatenate([np.tile(theta, 2), c4.theta]),
                       np.concatenate([np.tile(beta, 2), c4.beta]), [0] * 12 + [1] * 8)
    frame = line_frame([0.0, L, 2 * L])
    forms = ("stations", "distributed")
    assert make_plan(frame, sites, forms).elements == ("end", "distributed")
    assert make_plan(frame, sites, forms, elements=(None, "end")).elements == ("end", "end")
    with pytest.raises(ValueError, match="at least 3 distinct stations"):
        make_plan(frame, sites, forms, elements=("distributed", None))
    with pytest.raises(ValueError, match="unknown section-strain source"):
        default_element("ends")


def test_reconstruct_cli_json(capsys):
    import json

    from jifem.cli import main
    assert main(["reconstruct", "--case", "A", "--layout", "C3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == json_reference_keys("jifem reconstruct --json")
    assert out["units"] == {"length": "mm", "angle": "rad", "pct_error": "%"}
    assert set(out["ifem"]) == {"u", "v", "w", "theta_x", "theta_y", "theta_z"}
    assert out["pct_error"]["u"] is None and out["pct_error"]["theta_x"] is None
    assert abs(out["reference"]["v"] - paper.PAPER_TIP["A"]["v"]) < 0.02  # -14.73 vs ANSYS -14.74
    assert out["pct_error"]["v"] < 1e-6  # end loads: the end-load form is exact
