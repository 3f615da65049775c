"""Placement over a whole frame: layout spaces (exact member assignment, layouts never leave
their members), the frame criteria (a one-member frame gives the single-tube per-entry
criterion's values; jit and gradients) and the forward chain under an inverse frame."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jifem import paper
from jifem.forward.member_chain import member_chain, subdivide
from jifem.frame import member_axes
from jifem.paper import (cantilever_inverse_frame, cantilever_loads, paper_cantilever, wing_frame,
                         wing_inverse_frame)
from jifem.placement import entry_criterion as ec
from jifem.placement import frame_criterion as fc
from jifem.placement import frame_layout as fl
from jifem.placement import layout as lay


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
    spaces = fl.frame_spaces(inv, "end", 20, x_bounds_over_L=[(0.1, 0.9), (0.2, 0.8), (0.0, 1.0)],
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


def test_one_member_free_beta_frame_is_the_tube_space_and_criterion():
    inv = cantilever_inverse_frame()
    (space,) = fl.frame_spaces(inv, "end", 6, free_beta=True, beta_bounds_deg=(0.0, 90.0))
    tube = lay.layout_space(6, free_beta=True)
    for a, b in zip(fl.bounds(space), lay.bounds(tube)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12)
    lo, up = lay.bounds(tube)
    z = jax.random.uniform(jax.random.key(8), (tube.n_dims,), minval=lo, maxval=up)
    frame_sites, tube_sites = fl.decode(z, space), lay.decode(z, tube)
    for f in ("x", "theta", "beta", "member"):
        np.testing.assert_array_equal(np.asarray(getattr(frame_sites, f)),
                                      np.asarray(getattr(tube_sites, f)))
    n_el = 10
    fine = paper_cantilever(n_el)
    prob = fc.frame_problem(inv, "end", [(0, paper.LENGTH)], fine,
                            [cantilever_loads(fine, c) for c in "ABC"], "ABC")
    fm = fc.frame_model(prob, space.site_member())
    em = ec.entry_model(jax.random.key(0), "end", 6, estimator="analytic", dofs=(0, 1, 2),
                        n_elements=n_el)
    stat, ok = jax.jit(fc.rmsd_statistics)(frame_sites, fm)
    ref, ok_ref = jax.jit(ec.entry_statistics)(tube_sites, em)
    assert bool(ok) and bool(ok_ref)
    np.testing.assert_allclose(np.asarray(stat), np.asarray(ref), rtol=1e-6)
    c3 = paper.layout_sites("C3")  # the rule's angles lie in [0, 90]: the baseline is a start
    assert fl.encode(c3, space) is not None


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


@pytest.mark.parametrize("estimator", ["analytic", "montecarlo"])
def test_one_member_frame_gives_the_single_tube_criterion(estimator):
    n_el, key = 10, jax.random.key(5)
    sites = paper.layout_sites("C3")
    fine = paper_cantilever(n_el)
    prob = fc.frame_problem(cantilever_inverse_frame(), "end", [(0, paper.LENGTH)], fine,
                            [cantilever_loads(fine, c) for c in "ABC"], "ABC")
    fm = fc.frame_model(prob, np.zeros(6), key, estimator=estimator, n_draws=64)
    stat, ok = jax.jit(fc.rmsd_statistics)(sites, fm)
    em = ec.entry_model(key, "end", 6, estimator=estimator, n_draws=64, dofs=(0, 1, 2),
                        n_elements=n_el)
    ref, ok_ref = jax.jit(ec.entry_statistics)(sites, em)
    assert bool(ok) and bool(ok_ref)
    np.testing.assert_allclose(np.asarray(stat), np.asarray(ref), rtol=1e-6)
    perm = np.array([3, 1, 0, 5, 2, 4])
    shuffled = type(sites)(x=sites.x[perm], theta=sites.theta[perm], beta=sites.beta[perm],
                           member=sites.member[perm])
    np.testing.assert_allclose(np.asarray(jax.jit(fc.rmsd_statistics)(shuffled, fm)[0]),
                               np.asarray(stat), rtol=1e-9)


def test_frame_ratio_is_one_at_the_baseline_and_differentiable():
    wing, inv = wing_frame(elements_per_section=4), wing_inverse_frame(n_eval=4)
    from jifem.paper import wing_loads
    from jifem.studies.wing import _eval_points, section_sites
    prob = fc.frame_problem(inv.frame, "end", _eval_points(inv), wing.frame,
                            [wing_loads(wing, "tip", 2.0), wing_loads(wing, "distributed", 3.0)])
    base, _ = section_sites("C3", inv.frame)
    fm = fc.frame_model(prob, np.asarray(base.member), jax.random.key(2), estimator="montecarlo",
                        n_draws=8, baseline=base)
    assert float(jax.jit(fc.worst_ratio)(base, fm)) == pytest.approx(1.0, rel=1e-9)
    # Against the baseline's worst load case per dof: 1 at the baseline's own worst entries.
    fd = fc.frame_model(prob, np.asarray(base.member), jax.random.key(2), estimator="montecarlo",
                        n_draws=8, baseline=base, against="dof")
    r, _ = jax.jit(fc.entry_ratios)(base, fd)
    np.testing.assert_allclose(np.max(np.asarray(r), axis=0), 1.0, rtol=1e-9)
    assert np.all(np.asarray(r) <= 1.0 + 1e-12)
    with pytest.raises(ValueError, match="against"):
        fc.frame_model(prob, np.asarray(base.member), baseline=base, against="load")
    # A baseline in its own form (C4, distributed) against layouts fitted in the end form.
    c4, _ = section_sites("C4", inv.frame)
    prob_d = fc.frame_problem(inv.frame, "distributed", _eval_points(inv), wing.frame,
                              [wing_loads(wing, "tip", 2.0), wing_loads(wing, "distributed", 3.0)])
    mixed = fc.frame_model(prob, np.asarray(c4.member), jax.random.key(2),
                           estimator="montecarlo", n_draws=8, baseline=c4, baseline_problem=prob_d)
    own = fc.frame_model(prob_d, np.asarray(c4.member), jax.random.key(2),
                         estimator="montecarlo", n_draws=8)
    np.testing.assert_allclose(np.asarray(mixed.baseline),
                               np.asarray(jax.jit(fc.rmsd_statistics)(c4, own)[0]), rtol=1e-12)
    g = jax.jit(jax.grad(lambda x: fc.soft_worst_ratio(
        type(base)(x=x, theta=base.theta, beta=base.beta, member=base.member), fm)))(base.x)
    assert np.all(np.isfinite(np.asarray(g))) and np.any(np.asarray(g) != 0)
