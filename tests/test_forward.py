"""Forward Timoshenko frame model: closed forms, invariances, strains, transforms, CLI.

Most tests use frames of 4 nodes / 3 members, so the jitted solver compiles once for them.
"""

import contextlib
import io
import json

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jifem import forward as fw  # noqa: E402
from jifem import paper  # noqa: E402
from jifem.frame import free_dofs, make_frame, member_axes  # noqa: E402
from jifem.paper import cantilever_inverse_frame  # noqa: E402
from jifem.sensors import make_sites, strain_row  # noqa: E402

L = paper.LENGTH
SEC, MAT = paper.section(), paper.material()
E, G, NU = MAT.E, MAT.G, MAT.nu
A, I, J, K2 = SEC.A, SEC.Iy, SEC.J, SEC.k2y
EI, GA, GJ, EA = E * I, K2 * G * SEC.A, G * J, E * SEC.A
RTOL = 1e-9


@pytest.fixture(scope="module")
def beam3():
    frame = paper.paper_cantilever(3)
    return frame, fw.build_model(frame)


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)


def test_tip_loads_match_closed_forms_along_the_beam(beam3):
    frame, model = beam3
    Py, Pz, T, N = -100.0, 80.0, 2.0e4, 500.0
    loads = fw.make_loads(frame, nodal={3: (N, Py, Pz, T, 0, 0)})
    sol = fw.solve(model, loads)
    tip = np.asarray(sol.displacements[-1])
    assert _rel(tip[1], Py * L**3 / (3 * EI) + Py * L / GA) < RTOL
    assert _rel(tip[2], Pz * L**3 / (3 * EI) + Pz * L / GA) < RTOL
    assert _rel(tip[3], T * L / GJ) < RTOL
    assert _rel(tip[0], N * L / EA) < RTOL
    # interior points, on all three members (beam-level x -> member, local x)
    s = np.array([0.0, 37.0, 220.0, 301.5, 440.0, 600.0, 660.0])
    st = fw.chain_state(model, sol, fw.make_chain(frame), s)
    v = Py * s**2 * (3 * L - s) / (6 * EI) + Py * s / GA
    w = Pz * s**2 * (3 * L - s) / (6 * EI) + Pz * s / GA
    tz = Py * (2 * L * s - s**2) / (2 * EI)
    ty = -Pz * (2 * L * s - s**2) / (2 * EI)
    assert _rel(st.displacement, np.stack([N * s / EA, v, w], 1)) < RTOL
    assert _rel(st.rotation, np.stack([T * s / GJ, ty, tz], 1)) < RTOL
    one = np.ones_like(s)
    forces = np.stack([N * one, Py * one, Pz * one, T * one, -Pz * (L - s), -Py * (L - s)], 1)
    assert _rel(st.forces, forces) < RTOL
    strains = np.stack([N / EA * one, -Pz * (L - s) / EI, -Py * (L - s) / EI, Pz / GA * one,
                        Py / GA * one, T / GJ * one], 1)
    assert _rel(st.strains, strains) < RTOL


def test_uniform_member_load_matches_closed_forms(beam3):
    frame, model = beam3
    qx, qy, qz = 0.3, -1.0, 1.5
    loads = fw.make_loads(frame, member_uniform=np.tile([qx, qy, qz], (3, 1)))
    sol = fw.solve(model, loads)
    tip = np.asarray(sol.displacements[-1])
    assert _rel(tip[1], qy * L**4 / (8 * EI) + qy * L**2 / (2 * GA)) < RTOL
    assert _rel(tip[2], qz * L**4 / (8 * EI) + qz * L**2 / (2 * GA)) < RTOL
    assert _rel(tip[0], qx * L**2 / (2 * EA)) < RTOL
    s = np.array([0.0, 100.0, 219.9, 220.0, 500.0, 601.0, 660.0])
    st = fw.chain_state(model, sol, fw.make_chain(frame), s)
    v = qy * s**2 * (6 * L**2 - 4 * L * s + s**2) / (24 * EI) + qy * (L * s - s**2 / 2) / GA
    tz = qy * (3 * L**2 * s - 3 * L * s**2 + s**3) / (6 * EI)
    assert _rel(st.displacement[:, 1], v) < RTOL
    assert _rel(st.displacement[:, 0], qx * (L * s - s**2 / 2) / EA) < RTOL
    assert _rel(st.rotation[:, 2], tz) < RTOL
    assert _rel(st.forces[:, 1], qy * (L - s)) < RTOL  # Qy
    assert _rel(st.forces[:, 5], -qy * (L - s) ** 2 / 2) < RTOL  # Mz
    assert _rel(st.forces[:, 4], -qz * (L - s) ** 2 / 2) < RTOL  # My
    assert _rel(st.strains[:, 3], qz * (L - s) / GA) < RTOL  # e4
    # the integrated member field lands on the solved end node (exact stiffness + fixed-end forces)
    end = fw.member_state(model, sol, jnp.arange(3), model.length)
    got = jnp.concatenate([end.displacement, end.rotation], -1)
    assert _rel(got, sol.local_dofs[:, 6:]) < RTOL


def test_nodal_load_results_do_not_depend_on_the_mesh():
    tips = []
    for n in (1, 3, 10):
        frame = paper.paper_cantilever(n)
        sol = fw.solve(fw.build_model(frame), paper.cantilever_loads(frame, "A"))
        tips.append(np.asarray(sol.displacements[-1]))
    assert _rel(tips[0], tips[1]) < RTOL and _rel(tips[0], tips[2]) < RTOL


def _rotation(key):
    q, r = np.linalg.qr(np.random.default_rng(key).normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def test_rotated_cantilever_gives_rotated_answer(beam3):
    frame, model = beam3
    Q = _rotation(7)
    nodal = np.zeros((4, 6))
    nodal[3] = (50.0, -100.0, 80.0, 1e4, -3e3, 2e3)
    nodal[1] = (0.0, 20.0, -10.0, 0.0, 0.0, 0.0)
    q = np.tile([0.2, -1.0, 1.5], (3, 1))
    ref = fw.solve(model, fw.Loads(nodal, q))
    rframe = make_frame(np.asarray(frame.nodes) @ Q.T + np.array([10.0, -5.0, 3.0]),
                        frame.members, SEC, MAT, orientation=np.asarray(frame.orientation) @ Q.T,
                        supports={0: "clamped"})
    rnodal = np.concatenate([nodal[:, :3] @ Q.T, nodal[:, 3:] @ Q.T], 1)
    rsol = fw.solve(fw.build_model(rframe), fw.Loads(rnodal, q @ Q.T))
    d = np.asarray(ref.displacements)
    expect = np.concatenate([d[:, :3] @ Q.T, d[:, 3:] @ Q.T], 1)
    assert _rel(rsol.displacements, expect) < RTOL
    assert _rel(rsol.end_forces, ref.end_forces) < RTOL  # local quantities are invariant


def _balance(frame, loads, sol):
    nodes = np.asarray(frame.nodes)
    F = np.asarray(loads.nodal) + np.asarray(sol.reactions)
    total_f = F[:, :3].sum(0)
    total_m = (np.cross(nodes, F[:, :3]) + F[:, 3:]).sum(0)
    lengths, _ = member_axes(frame, np)
    q = np.asarray(loads.member_uniform) * lengths[:, None]  # resultant per member
    mid = nodes[np.asarray(frame.members)].mean(1)
    return total_f + q.sum(0), total_m + np.cross(mid, q).sum(0)


def test_reactions_balance_the_loads(beam3):
    frame, model = beam3
    nodal = np.zeros((4, 6))
    nodal[2] = (5.0, -100.0, 80.0, 1e4, -3e3, 2e3)
    loads = fw.Loads(nodal, np.tile([0.2, -1.0, 1.5], (3, 1)))
    sol = fw.solve(model, loads)
    f, m = _balance(frame, loads, sol)
    assert np.max(np.abs(f)) < 1e-9 * 1e3 and np.max(np.abs(m)) < 1e-9 * 1e6
    assert np.all(np.asarray(sol.reactions)[1:] == 0)


def test_bad_models_raise_before_any_solve(beam3):
    frame, _ = beam3
    with pytest.raises(ValueError, match="zero length"):
        make_frame([[0, 0, 0], [0, 0, 0], [1, 0, 0]], [[0, 1], [1, 2]], SEC, MAT)
    with pytest.raises(ValueError, match="belong to no member"):
        make_frame([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1]], SEC, MAT)
    with pytest.raises(ValueError, match="parallel"):
        make_frame([[0, 0, 0], [1, 0, 0]], [[0, 1]], SEC, MAT, orientation=[2, 0, 0])
    import dataclasses
    with pytest.raises(ValueError, match="belong to no member"):  # bypassing make_frame
        fw.check_frame(dataclasses.replace(frame, members=np.array([[0, 1], [1, 2], [2, 1]])))
    line = [[0, 0, 0], [300, 0, 0], [660, 0, 0]]
    for supports in ({}, {0: "pinned"}, {0: "pinned", 2: "pinned"},
                     {0: (True, True, True, False, True, True)}):
        with pytest.raises(ValueError, match="mechanism"):
            fw.build_model(make_frame(line, [[0, 1], [1, 2]], SEC, MAT, supports=supports))
    ok = make_frame(line, [[0, 1], [1, 2]], SEC, MAT,
                    supports={0: (True, True, True, True, False, False), 2: "pinned"})
    fw.check_frame(ok)  # simply supported with torsion held: not a mechanism
    two = make_frame([[0, 0, 0], [1, 0, 0], [5, 0, 0], [6, 0, 0]], [[0, 1], [2, 3]], SEC, MAT,
                     supports={0: "clamped"})
    with pytest.raises(ValueError, match=r"mechanism: the part with nodes \[2, 3\]"):
        fw.check_frame(two)


def test_flow_and_kinematic_strains_agree_without_shear_and_differ_by_2k2_with_it(beam3):
    frame, model = beam3
    th = np.deg2rad(np.array([-120.0, -30.0, 0.0, 45.0, 120.0, 170.0]))
    be = np.deg2rad(np.array([0.0, 45.0, 45.0, 30.0, -45.0, 60.0]))
    sites = make_sites(np.array([10.0, 50.0, 100.0, 150.0, 200.0, 210.0]), th, be,
                       np.array([0, 0, 1, 1, 2, 2]))
    # tip moments + axial force + torsion: no shear force, models agree
    no_shear = fw.make_loads(frame, nodal={3: (300.0, 0, 0, 2e4, 5e4, -3e4)})
    sol = fw.solve(model, no_shear)
    flow = fw.site_strains(model, sol, sites, "flow")
    kin = fw.site_strains(model, sol, sites, "kinematic")
    assert _rel(flow, kin) < RTOL
    # pure transverse tip forces: the axial parts agree, the shear parts differ by 2 k2
    sol = fw.solve(model, fw.make_loads(frame, nodal={3: (0, -100.0, 80.0)}))
    axial = fw.site_strains(model, sol, make_sites(sites.x, th, 0 * be, sites.member), "flow")
    c, s = np.cos(be), np.sin(be)
    ax = axial * (c**2 - NU * s**2)
    flow = fw.site_strains(model, sol, sites, "flow")
    kin = fw.site_strains(model, sol, sites, "kinematic")
    sheared = np.abs(np.asarray(kin - ax)) > 1e-9
    assert sheared.sum() >= 4
    assert _rel((flow - ax)[sheared] / (kin - ax)[sheared], 2 * K2 * np.ones(sheared.sum())) < 1e-9


def test_kinematic_site_strain_equals_finite_differences_of_the_displacement_field(beam3):
    frame, model = beam3
    loads = fw.Loads(fw.make_loads(frame, nodal={3: (200.0, -100.0, 80.0, 2e4, 1e3, -2e3)}).nodal,
                     np.tile([0.1, -1.0, 1.5], (3, 1)))
    sol = fw.solve(model, loads)
    R = SEC.R
    m = np.array([0, 1, 2, 0, 1, 2])
    x = np.array([80.0, 30.0, 150.0, 1.0, 219.0, 110.0])
    th = np.array([0.7, -2.1, 2.9, 0.0, 1.6, -0.4])
    be = np.array([0.5, -0.8, 1.1, 0.785, 0.3, -1.2])
    p = np.stack([R * np.cos(th), R * np.sin(th)], 1)  # (6, 2) surface points (y, z)

    def u3d(x, p):  # (6, 3) displacements of material points (x, y, z) from the member fields
        st = fw.member_state(model, sol, m, x)
        (u, v, w), (tx, ty, tz) = st.displacement.T, st.rotation.T
        y, z = p.T
        return np.stack([u + z * ty - y * tz, v - z * tx, w + y * tx], 1)

    h = 1e-3
    grad = np.zeros((6, 3, 3))  # d u_i / d X_j
    grad[:, :, 0] = (u3d(x + h, p) - u3d(x - h, p)) / (2 * h)
    for j in range(2):
        dp = np.zeros(2)
        dp[j] = h
        grad[:, :, 1 + j] = (u3d(x, p + dp) - u3d(x, p - dp)) / (2 * h)
    eps = 0.5 * (grad + np.swapaxes(grad, 1, 2))
    d = np.stack([np.cos(be), -np.sin(be) * np.sin(th), np.sin(be) * np.cos(th)], 1)
    fd = np.einsum("ni,nij,nj->n", d, eps, d) - NU * np.sin(be) ** 2 * eps[:, 0, 0]  # hoop -nu e_x
    got = np.asarray(fw.site_strains(model, sol, make_sites(x, th, be, m), "kinematic"))
    np.testing.assert_allclose(got, fd, rtol=1e-7, atol=1e-12)
    st = fw.member_state(model, sol, m, x)
    np.testing.assert_allclose(got, np.einsum("ni,ni->n", strain_row(th, be, R, NU), st.strains),
                               rtol=1e-13)


def test_site_at_a_loaded_node_reads_the_mean_of_both_sides():
    frame = paper.paper_cantilever(10)
    model = fw.build_model(frame)
    sol = fw.solve(model, paper.cantilever_loads(frame, "B"))
    coarse = cantilever_inverse_frame()
    sites = fw.locate_sites(frame, coarse, make_sites([330.0, 330.0], [0.3, -2.0], [0.7, 0.7]))
    np.testing.assert_array_equal(np.asarray(sites.member), [5, 5])
    np.testing.assert_allclose(np.asarray(sites.x), 0.0, atol=1e-9)
    left = fw.site_strains(model, sol, sites, side="left")
    right = fw.site_strains(model, sol, sites, side="right")
    mean = fw.site_strains(model, sol, sites)
    assert np.all(np.abs(np.asarray(left - right)) > 1e-8)  # the shear jumps at the loaded node
    np.testing.assert_allclose(mean, 0.5 * (left + right), rtol=1e-12)
    # left = member 4 at its end, right = member 5 at its start
    l4 = fw.site_strains(model, sol, make_sites([66.0, 66.0], sites.theta, sites.beta, [4, 4]),
                         side="right")
    np.testing.assert_allclose(l4, right, rtol=1e-12)
    st = fw.member_state(model, sol, jnp.array([4, 5]), jnp.array([66.0, 0.0]))
    assert _rel(st.forces[0, 1] - st.forces[1, 1], -1.0 * 20) < 1e-9  # Fy = -1 N x 200/10
    # the same through the chain (beam-level x), vmapped over draws
    chain = fw.make_chain(frame)
    on_chain = fw.site_strains_on_chain(model, sol, chain, jnp.array([330.0, 330.0]),
                                        sites.theta, sites.beta)
    np.testing.assert_allclose(on_chain, mean, rtol=1e-12)


def test_locate_sites_checks_the_fine_member():
    frame = paper.paper_cantilever(10)
    layout = paper.layout_sites("C4")
    sites = fw.locate_sites(frame, cantilever_inverse_frame(), layout)
    beam_x = np.asarray(sites.x) + 66.0 * np.asarray(sites.member)
    np.testing.assert_allclose(beam_x, np.asarray(layout.x), atol=1e-9)
    twisted = make_frame([[0, 0, 0], [L, 0, 0]], [[0, 1]], SEC, MAT, orientation=[0, 0, 1],
                         supports={0: "clamped"})
    with pytest.raises(ValueError, match="local y"):
        fw.locate_sites(frame, twisted, layout)
    off = make_frame([[0, 1, 0], [L, 1, 0]], [[0, 1]], SEC, MAT, supports={0: "clamped"})
    with pytest.raises(ValueError, match="lies on no member"):
        fw.locate_sites(frame, off, layout)
    backwards = make_frame([[L, 0, 0], [0, 0, 0]], [[0, 1]], SEC, MAT, supports={1: "clamped"})
    with pytest.raises(ValueError, match="opposite"):
        fw.locate_sites(frame, backwards, layout)


def test_jit_equals_no_jit_and_vmap_equals_loop(beam3):
    frame, model = beam3
    loads = fw.Loads(fw.make_loads(frame, nodal={3: (5.0, -100.0, 80.0, 1e4, 0, 0)}).nodal,
                     np.tile([0.1, -1.0, 1.5], (3, 1)))
    sites = make_sites([10.0, 120.0, 219.0, 220.0, 400.0, 660.0], [0.3, -1.0, 2.5, 0.1, 1.0, 2.0],
                       [0.0, 0.78, 0.3, 0.5, -0.7, 0.2], [0, 1, 2, 1, 1, 2])
    sol = fw.solve(model, loads)
    # the factored, masked solve equals a plain numpy solve on the free dof
    K = np.asarray(model.K)
    f = np.asarray(fw.assemble_loads(frame, loads))
    free = free_dofs(frame)
    u = np.zeros(24)
    u[free] = np.linalg.solve(K[np.ix_(free, free)], f[free])
    assert _rel(sol.displacements.reshape(-1), u) < 1e-12
    eps = fw.site_strains(model, sol, sites)
    with jax.disable_jit():
        eps_e = fw.site_strains(model, sol, sites)
    assert _rel(eps_e, eps) < 1e-12
    # batch of load cases: solve_batch and solve_vectors on (n_loads, n_dof)
    batch = jax.tree_util.tree_map(lambda a: jnp.stack([a, 2 * a, -a]), loads)
    sols = fw.solve_batch(model, batch)
    assert _rel(sols.displacements[1], 2 * sol.displacements) < 1e-12
    f = jnp.stack([fw.assemble_loads(frame, loads), -fw.assemble_loads(frame, loads)])
    u = fw.solve_vectors(model, f)
    assert u.shape == (2, 24) and _rel(u[1], -sol.displacements.reshape(-1)) < 1e-12
    # misplaced sites of Monte-Carlo draws: vmap over draws of traced (s, theta, beta)
    chain = fw.make_chain(frame)
    rng = np.random.default_rng(0)
    s, th, be = rng.uniform(0.0, L, (5, 6)), rng.uniform(-3.0, 3.0, (5, 6)), np.full((5, 6), 0.6)
    f_draw = jax.jit(jax.vmap(lambda a, b, c: fw.site_strains_on_chain(model, sol, chain, a, b, c)))
    got = f_draw(s, th, be)
    loop = np.array([fw.site_strains_on_chain(model, sol, chain, s[i], th[i], be[i])
                     for i in range(5)])
    assert _rel(got, loop) < 1e-12
    # and differentiable in the site position
    g = jax.grad(lambda x: fw.site_strains_on_chain(model, sol, chain, x, 0.3, 0.6))(200.0)
    h = 1e-3
    fd = (fw.site_strains_on_chain(model, sol, chain, 200.0 + h, 0.3, 0.6)
          - fw.site_strains_on_chain(model, sol, chain, 200.0 - h, 0.3, 0.6)) / (2 * h)
    assert abs(float(g) - float(fd)) < 1e-6 * abs(float(g))


def test_paper_load_cases_keep_their_totals_and_match_ansys_tip_values():
    for n in (3, 10):
        frame = paper.paper_cantilever(n)
        for case, spec in paper.LOAD_CASES.items():
            total = np.asarray(paper.cantilever_loads(frame, case).nodal)[:, :3].sum(0)
            expect = np.asarray(spec["tip"]) + 200 * np.asarray(spec["per_node"])
            expect = expect + sum(np.asarray(f) for _, f in spec["point"])
            np.testing.assert_allclose(total, expect, rtol=1e-12)
    frame = paper.paper_cantilever(200)
    nodal = np.asarray(paper.cantilever_loads(frame, "C").nodal)
    assert set(np.flatnonzero(nodal[:, 2])) == {49, 99, 149, 199}  # nodes at 0.245L .. 0.995L
    model = fw.build_model(frame)
    tol = {"v": 0.02, "w": 0.06, "theta_y": 0.005, "theta_z": 0.005}
    for case in "ABC":
        tip = np.asarray(fw.solve(model, paper.cantilever_loads(frame, case)).displacements[-1])
        for k, t in tol.items():
            i = ("u", "v", "w", "theta_x", "theta_y", "theta_z").index(k)
            assert abs(tip[i] - paper.PAPER_TIP[case][k]) < t, (case, k, tip[i])


def test_cli_forward_json_contract(capsys):
    from jifem.cli import main
    assert main(["forward", "--case", "A", "--elements", "3", "--layout", "C1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"tip", "strains", "units"}
    assert out["units"] == {"length": "mm", "angle": "rad", "strain": "strain"}
    assert set(out["tip"]) == {"u", "v", "w", "theta_x", "theta_y", "theta_z"}
    assert len(out["strains"]) == 6
    # the JSON's strains are mm/mm, the text table's the same values in microstrain
    assert main(["forward", "--case", "A", "--elements", "3", "--layout", "C1"]) == 0
    table = capsys.readouterr().out.split("micro-strain:")[1].splitlines()[3:]
    assert [float(row.split()[-1]) for row in table] == pytest.approx(
        [1e6 * e for e in out["strains"]], abs=1e-3)
    assert abs(out["tip"]["v"] - (-100 * L**3 / (3 * EI) - 100 * L / GA)) < 1e-9
    assert main(["forward", "--case", "B", "--elements", "3"]) == 0
    text = capsys.readouterr().out
    assert "paper ANSYS" in text and "-11.1400" in text
    buf = io.StringIO()
    with contextlib.redirect_stderr(buf):
        assert main(["forward", "--case", "A", "--elements", "0"]) == 2
