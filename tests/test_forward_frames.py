"""Forward model on 3D frames: a space corner frame against a hand calculation, the wing frame."""

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jifem import forward as fw  # noqa: E402
from jifem import paper  # noqa: E402
from jifem.frame import make_frame, member_axes  # noqa: E402
from jifem.paper import wing_inverse_frame  # noqa: E402
from jifem.sensors import make_sites  # noqa: E402

SEC, MAT = paper.section(), paper.material()
EI, GJ, EA = MAT.E * SEC.Iy, MAT.G * SEC.J, MAT.E * SEC.A
GA = SEC.k2y * MAT.G * SEC.A


def _balance(frame, loads, sol):
    nodes = np.asarray(frame.nodes)
    F = np.asarray(loads.nodal) + np.asarray(sol.reactions)
    lengths, _ = member_axes(frame, np)
    q = np.asarray(loads.member_uniform) * lengths[:, None]
    mid = nodes[np.asarray(frame.members)].mean(1)
    f = F[:, :3].sum(0) + q.sum(0)
    m = (np.cross(nodes, F[:, :3]) + F[:, 3:]).sum(0) + np.cross(mid, q).sum(0)
    return f, m


def test_space_corner_frame_matches_virtual_work_hand_calculation():
    """Clamp at the origin, members along X (a), then Y (b), then Z (c); force P at the free end.

    Unit-load method (statically determinate, so exact for the linear Timoshenko frame), with
    complementary energy N^2/2EA + Q^2/2k2GA + Mx^2/2GJ + M^2/2EI per length:
      P along X: Z-member bends (lever c); Y-member bends (lever s) and twists (P c);
        X-member is stretched and bends about Y (P c) and Z (P b):
        dx = P [c^3/3EI + c/k2GA + b^3/3EI + b/k2GA + c^2 b/GJ + a/EA + a (b^2 + c^2)/EI]
      P along Z: Z-member is stretched; Y-member bends (lever s); X-member bends (lever a - x)
        and twists (P b):
        dz = P [c/EA + b^3/3EI + b/k2GA + a^3/3EI + a/k2GA + b^2 a/GJ]
    """
    a, b, c, P = 400.0, 250.0, 150.0, 60.0
    nodes = [[0, 0, 0], [a, 0, 0], [a, b, 0], [a, b, c]]
    frame = make_frame(nodes, [[0, 1], [1, 2], [2, 3]], SEC, MAT, supports={0: "clamped"})
    model = fw.build_model(frame)
    nodal = np.zeros((3, 4, 6))
    nodal[0, 3, 0] = P
    nodal[1, 3, 2] = P
    nodal[2, 3, :3] = (P, 0.0, P)
    loads = fw.Loads(jnp.asarray(nodal), jnp.zeros((3, 3, 3)))
    sols = fw.solve_batch(model, loads)
    tip = np.asarray(sols.displacements[:, 3])
    dx = P * (c**3 / (3 * EI) + c / GA + b**3 / (3 * EI) + b / GA + c**2 * b / GJ + a / EA
              + a * (b**2 + c**2) / EI)
    dz = P * (c / EA + b**3 / (3 * EI) + b / GA + a**3 / (3 * EI) + a / GA + b**2 * a / GJ)
    assert abs(tip[0, 0] - dx) < 1e-9 * dx
    assert abs(tip[1, 2] - dz) < 1e-9 * dz
    np.testing.assert_allclose(tip[2], tip[0] + tip[1], rtol=1e-12, atol=1e-15)  # superposition
    # Maxwell-Betti reciprocity: x-displacement under Pz equals z-displacement under Px
    assert abs(tip[1, 0] - tip[0, 2]) < 1e-9 * abs(tip[0, 2])
    # reactions balance the loads (forces and moments about the origin)
    for k in range(3):
        sol_k = jax.tree_util.tree_map(lambda x: x[k], sols)
        f, m = _balance(frame, fw.Loads(nodal[k], np.zeros((3, 3))), sol_k)
        assert np.max(np.abs(f)) < 1e-9 and np.max(np.abs(m)) < 1e-6
    # section forces of the middle (Y) member at its mid-length under P along X: shear force
    # along the member's local axis that is global X, torsion P c about global Y
    st = fw.member_state(model, jax.tree_util.tree_map(lambda x: x[0], sols), 1, b / 2)
    _, rot = member_axes(frame, np)
    force_global = rot[1].T @ np.asarray(st.forces[:3])  # (N, Qy, Qz) -> global
    np.testing.assert_allclose(force_global, [P, 0, 0], atol=1e-9)
    assert abs(abs(float(st.forces[3])) - P * c) < 1e-9 * P * c


@pytest.fixture(scope="module")
def wing():
    w = paper.wing_frame(elements_per_section=2)
    return w, fw.build_model(w.frame)


def test_wing_frame_topology_and_loads(wing):
    w, model = wing
    frame = w.frame
    np.testing.assert_allclose(w.boundaries, [0, 2000 / 3, 4000 / 3, 2000])
    assert frame.n_members == 2 * 6 + 4 and w.rib_members.size == 4
    assert np.all(np.asarray(frame.fixed)[[w.main_nodes[0], w.rear_nodes[0]]])
    R = np.asarray(frame.section.R)
    assert np.all(R[w.main_members] == 13.0) and np.all(R[w.rear_members] == 11.5)
    for kg in (paper.WING_TIP_KG[0], paper.WING_DISTRIBUTED_KG[-1]):
        for kind, ml in (("tip", False), ("distributed", False), ("distributed", True)):
            loads = paper.wing_loads(w, kind, kg, member_load=ml)
            lengths, _ = member_axes(frame, np)
            total = np.asarray(loads.nodal)[:, :3].sum(0) + (
                np.asarray(loads.member_uniform) * lengths[:, None]).sum(0)
            np.testing.assert_allclose(total, [0, -kg * paper.GRAVITY, 0], rtol=1e-12)
    with pytest.raises(ValueError, match="kind"):
        paper.wing_loads(w, "wind", 1.0)


def test_wing_tip_load_deflects_the_main_spar_less_than_alone(wing):
    w, model = wing
    W = paper.WING_TIP_KG[-1] * paper.GRAVITY
    loads = paper.wing_loads(w, "tip", paper.WING_TIP_KG[-1])
    sol = fw.solve(model, loads)
    v_tip = float(sol.displacements[w.main_nodes[-1], 1])
    alone = W * 2000.0**3 / (3 * EI) + W * 2000.0 / GA
    assert -alone < v_tip < -0.2 * alone  # the ribs make the rear spar share the load
    v_rear = float(sol.displacements[w.rear_nodes[-1], 1])
    assert v_tip < v_rear < 0
    f, m = _balance(w.frame, loads, sol)
    assert np.max(np.abs(f)) < 1e-9 * W and np.max(np.abs(m)) < 1e-9 * W * 2000
    # the main spar as a chain: fields at the inverse model's evaluation points
    inv = wing_inverse_frame()
    assert inv.frame.n_members == 3 and inv.eval_x.shape == (16,) and inv.eval_x[-1] == 2000.0
    chain = fw.make_chain(w.frame, w.main_members)
    st = fw.chain_state(model, sol, chain, inv.eval_x)
    assert abs(float(st.displacement_global[-1, 1]) - v_tip) < 1e-12 * abs(v_tip)
    assert np.all(np.diff(np.asarray(st.displacement_global[:, 1])) < 0)  # monotone
    # C4-pattern gratings on the inverse members map onto the forward main spar
    x = np.array([0.2, 0.5, 0.8, 0.2, 0.5, 0.8]) * 2000 / 3
    sites = make_sites(x, np.zeros(6), np.zeros(6), np.array([0, 0, 0, 1, 2, 2]))
    fine = fw.locate_sites(w.frame, inv.frame, sites)
    assert set(np.asarray(fine.member).tolist()) <= set(w.main_members.tolist())
    eps = fw.site_strains(model, sol, fine)
    on_chain = fw.site_strains_on_chain(model, sol, chain, x + 2000 / 3 * np.array(sites.member),
                                        sites.theta, sites.beta)
    np.testing.assert_allclose(eps, on_chain, rtol=1e-12)
    assert np.all(np.asarray(eps) > 0)  # theta = 0 is +y: tension under a -Y tip load
