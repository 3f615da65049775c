"""Placement over a whole frame: layout spaces (exact member assignment, layouts never leave
their members), the frame criteria (a one-member frame gives the single-tube per-entry
criterion's values; jit and gradients) and the forward chain under an inverse frame."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jifem import paper
from jifem.paper import cantilever_loads, paper_cantilever, wing_frame
from jifem.forward.member_chain import member_chain, subdivide
from jifem.frame import member_axes
from jifem.paper import cantilever_inverse_frame, wing_inverse_frame
from jifem.uncertainty import sampling as mc
from jifem.uncertainty.readout import make_pieces, readout
from jifem.uncertainty import perturbation as pert
from jifem.inverse import cantilever_tip_operator
from jifem.placement import criteria as fc
from jifem.placement import problem as pr
from jifem.placement import space as fl


def test_count_splits_enumerate_every_assignment_exactly():
    splits = fl.count_splits(20, [6, 6, 6])
    assert len(splits) == 6 and len(set(splits)) == 6  # C(2 + 2, 2)
    assert all(sum(c) == 20 and min(c) >= 6 for c in splits)
    assert fl.count_splits(24, [8, 8, 8]) == [(8, 8, 8)]
    with pytest.raises(ValueError, match="cannot be split"):
        fl.count_splits(20, [8, 8, 8])


def _in_segments(x, space):
    """Whether every x lies in one of its member's allowed intervals (the pieces' bounds)."""
    seg = np.asarray(space.x_segments)[space.site_group()]  # (n, K, 2)
    return np.any((x[..., None] >= seg[None, :, :, 0] - 1e-9)
                  & (x[..., None] <= seg[None, :, :, 1] + 1e-9), axis=-1)


@pytest.mark.parametrize("free_beta,cut", [(False, False), (True, False), (True, True)])
def test_decoded_layouts_never_leave_their_members(free_beta, cut):
    inv = wing_inverse_frame().frame
    L0 = float(np.asarray(member_axes(inv, np)[0])[0])
    # cut: member 1 has joints at 0.3 L and 0.55 L (three pieces), member 2 one at 0.5 L
    pieces = ([(0.0, L0), (0.0, 0.3 * L0, 0.55 * L0, L0), (0.0, 0.5 * L0, L0)] if cut
              else None)
    spaces = fl.layout_spaces(inv, "end", 20, x_bounds_over_L=[(0.1, 0.9), (0.2, 0.8), (0.0, 1.0)],
                             free_beta=free_beta, beta_bounds_deg=(10.0, 80.0), pieces=pieces)
    assert len(spaces) == 6
    L = np.asarray(spaces[0].length)
    if cut:  # member 1's intervals: 0.2-0.8 of each piece, in mm
        np.testing.assert_allclose(np.asarray(spaces[0].x_segments)[1] / L0,
                                   [[0.06, 0.24], [0.35, 0.5], [0.64, 0.91]], rtol=1e-12)
    for space in spaces:
        lo, up = fl.bounds(space)
        z = jax.random.uniform(jax.random.key(3), (200, space.n_dims), minval=-5e3, maxval=5e3)
        z = jnp.concatenate([z, lo[None], up[None]])  # far outside the box, and its corners
        sites = jax.vmap(lambda v: fl.decode(v, space))(z)
        m = np.asarray(sites.member)
        assert np.all(m == space.site_member()[None])
        x = np.asarray(sites.x)
        assert np.all(_in_segments(x, space))
        assert np.all(x >= 0) and np.all(x <= L[space.site_group()])
        if cut:  # every piece of member 1 is reached, and no x falls between them
            on1 = x[:, space.site_group() == 1].ravel() / L0
            for a, b in [(0.06, 0.24), (0.35, 0.5), (0.64, 0.91)]:
                assert np.any((on1 > a + 1e-3) & (on1 < b - 1e-3))
        beta = np.rad2deg(np.asarray(sites.beta))
        if free_beta:
            assert space.n_dims == 3 * space.n_sites
            assert np.all(beta >= 10.0 - 1e-9) and np.all(beta <= 80.0 + 1e-9)
            inside = jax.random.uniform(jax.random.key(4), (space.n_dims,), minval=lo, maxval=up)
            back = fl.encode(fl.decode(inside, space), space)
            np.testing.assert_allclose(np.asarray(back), np.asarray(inside), rtol=1e-12)
        else:
            assert (beta[0] > 0).sum() == 3  # one tilted per member
    rows = fl.layout_rows(fl.decode(lo, spaces[0]), inv)
    assert [r[0] for r in rows] == spaces[0].site_member().tolist()
    back = fl.sites_from_rows(rows, inv)
    np.testing.assert_allclose(np.asarray(back.x), np.asarray(fl.decode(lo, spaces[0]).x))


def test_tube_space_is_the_papers_box_and_c3_lies_in_it():
    inv = cantilever_inverse_frame()
    space = fl.tube_space(6, free_beta=True, beta_bounds_deg=(0.0, 90.0), frame=inv)
    lo, up = fl.bounds(space)
    L = paper.LENGTH
    np.testing.assert_allclose(np.asarray(lo), [0.2 * L] * 6 + [-np.pi] * 6 + [0.0] * 6)
    np.testing.assert_allclose(np.asarray(up), [0.8 * L] * 6 + [np.pi] * 6 + [np.pi / 2] * 6)
    c3 = paper.layout_sites("C3")  # the rule's angles lie in [0, 90]: the baseline is a start
    z = fl.encode(c3, space)
    assert z is not None
    back = fl.decode(z, space)
    np.testing.assert_allclose(np.sort(np.asarray(back.x)), np.sort(np.asarray(c3.x)))
    rule = fl.tube_space(6, frame=inv)  # one grating at 45 deg: 6 choices of its row
    assert fl.n_choices(rule) == 6 and np.asarray(fl.encode(c3, rule)).shape == (12,)


@pytest.mark.parametrize("row, match", [([3, 0.5, 0, 0], "member 3, which does not exist"),
                                        ([1, 1.2, 0, 0], "outside its member 1")])
def test_rows_naming_a_missing_member_or_off_the_member_are_refused(row, match):
    with pytest.raises(ValueError, match=match):
        fl.sites_from_rows([[0, 0.5, 0, 0], row], wing_inverse_frame().frame)


def test_member_chain_of_the_wing_is_its_main_spar():
    wing, inv = wing_frame(elements_per_section=4), wing_inverse_frame()
    chain, offsets = member_chain(wing.frame, inv.frame)
    np.testing.assert_array_equal(np.asarray(chain.members), wing.main_members)
    np.testing.assert_allclose(offsets, np.asarray(inv.frame.nodes)[:3, 0])
    fine = subdivide(inv.frame, 4)
    assert fine.n_members == 12
    chain2, _ = member_chain(fine, inv.frame)
    np.testing.assert_allclose(np.asarray(chain2.offsets), np.asarray(chain.offsets))


def test_one_member_frame_gives_the_clamped_tip_operators_errors():
    """The tube as a frame of one member (global solve, G_points at the tip) against an
    independent path: the clamped element's 6 x 6 tip solve (cantilever_tip_operator) fed the
    same Monte-Carlo chain; and the analytic estimate near the Monte Carlo's."""
    n_el, key = 10, jax.random.key(5)
    sites = paper.layout_sites("C3")
    tube = pr.tube_problem("end", n_elements=n_el)
    fm = fc.robust_model(tube, np.zeros(6), key, estimator="montecarlo", n_draws=64,
                         dofs=(0, 1, 2))
    err, ok = jax.jit(fc.point_errors)(sites, fm)  # (3, 64, 1, 3)
    op = cantilever_tip_operator(sites.x, sites.theta, sites.beta, length=paper.LENGTH,
                                 section=paper.section(), material=paper.material(), form="end")
    rank = np.argsort(np.lexsort((np.asarray(sites.beta), np.asarray(sites.theta),
                                  np.asarray(sites.x))))
    d = fm.draws
    draws = pert.Draws(u=d.u[:, rank], z=d.z[:, rank], g=d.g[:, rank], tau=d.tau)
    for c in range(3):
        sol = jax.tree_util.tree_map(lambda a: a[c], tube.solutions)
        setup = readout(tube.model, sol, tube.chain, sites, make_pieces([(0.0, paper.LENGTH)]),
                        op.G[:3], tube.reference[c, 0, :3])
        ref = mc.outputs(draws, setup, fm.perturbation) - setup.reference
        np.testing.assert_allclose(np.asarray(err[c, :, 0, :]), np.asarray(ref), rtol=1e-7,
                                   atol=1e-9)
    assert bool(ok)
    stat = np.asarray(jax.jit(fc.rmsd_statistics)(sites, fm)[0])
    an = fc.robust_model(tube, np.zeros(6), dofs=(0, 1, 2))
    stat_an = np.asarray(jax.jit(fc.rmsd_statistics)(sites, an)[0])
    np.testing.assert_allclose(stat_an[:, 1:], stat[:, 1:], rtol=0.35)  # 64 draws
    perm = np.array([3, 1, 0, 5, 2, 4])
    shuffled = type(sites)(x=sites.x[perm], theta=sites.theta[perm], beta=sites.beta[perm],
                           member=sites.member[perm])
    np.testing.assert_allclose(np.asarray(jax.jit(fc.rmsd_statistics)(shuffled, fm)[0]),
                               stat, rtol=1e-9)


def test_frame_ratio_is_one_at_the_baseline_and_differentiable():
    wing, inv = wing_frame(elements_per_section=4), wing_inverse_frame(n_eval=4)
    from jifem.paper import wing_loads
    from jifem.studies.wing import _eval_points, section_sites
    prob = pr.frame_problem(inv.frame, "end", _eval_points(inv), wing.frame,
                            [wing_loads(wing, "tip", 2.0), wing_loads(wing, "distributed", 3.0)])
    base, _ = section_sites("C3", inv.frame)
    fm = fc.robust_model(prob, np.asarray(base.member), jax.random.key(2), estimator="montecarlo",
                        n_draws=8, baseline=base)
    assert float(jax.jit(fc.worst_ratio)(base, fm)) == pytest.approx(1.0, rel=1e-9)
    # Against the baseline's worst load case per dof: 1 at the baseline's own worst entries.
    fd = fc.robust_model(prob, np.asarray(base.member), jax.random.key(2), estimator="montecarlo",
                        n_draws=8, baseline=base, against="dof")
    r, _ = jax.jit(fc.entry_ratios)(base, fd)
    np.testing.assert_allclose(np.max(np.asarray(r), axis=0), 1.0, rtol=1e-9)
    assert np.all(np.asarray(r) <= 1.0 + 1e-12)
    with pytest.raises(ValueError, match="against"):
        fc.robust_model(prob, np.asarray(base.member), baseline=base, against="load")
    # A baseline in its own form (C4, distributed) against layouts fitted in the end form.
    c4, _ = section_sites("C4", inv.frame)
    prob_d = pr.frame_problem(inv.frame, "distributed", _eval_points(inv), wing.frame,
                              [wing_loads(wing, "tip", 2.0), wing_loads(wing, "distributed", 3.0)])
    mixed = fc.robust_model(prob, np.asarray(c4.member), jax.random.key(2),
                           estimator="montecarlo", n_draws=8, baseline=c4, baseline_problem=prob_d)
    own = fc.robust_model(prob_d, np.asarray(c4.member), jax.random.key(2),
                         estimator="montecarlo", n_draws=8)
    np.testing.assert_allclose(np.asarray(mixed.baseline),
                               np.asarray(jax.jit(fc.rmsd_statistics)(c4, own)[0]), rtol=1e-12)
    g = jax.jit(jax.grad(lambda x: fc.soft_worst_ratio(
        type(base)(x=x, theta=base.theta, beta=base.beta, member=base.member), fm)))(base.x)
    assert np.all(np.isfinite(np.asarray(g))) and np.any(np.asarray(g) != 0)
