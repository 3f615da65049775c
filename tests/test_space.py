"""The layout space's round trips (hypothesis): encode(decode(z)) = z for any z in the box, on a
tube and on frames cut at joints, with the tilt rule and with free angles; chex checks the
decoded layout's shapes."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from jifem.frame import member_axes
from jifem.paper import wing_inverse_frame
from jifem.placement import space as sp

jax.config.update("jax_enable_x64", True)

WING = wing_inverse_frame().frame
L0 = float(np.asarray(member_axes(WING, np)[0])[0])
PIECES = [(0.0, L0), (0.0, 0.3 * L0, 0.55 * L0, L0), (0.0, 0.5 * L0, L0)]
SPACES = (sp.layout_spaces(WING, "end", 19, pieces=PIECES)
          + sp.layout_spaces(WING, "end", 18, free_beta=True, beta_bounds_deg=(-90.0, 90.0))
          + [sp.tube_space(7, n_tilted=2), sp.tube_space(6, free_beta=True)])
DECODE = jax.jit(sp.decode)


@settings(max_examples=30, deadline=None)
@given(i=st.integers(0, len(SPACES) - 1),
       u=st.lists(st.floats(0.0, 1.0), min_size=57, max_size=57))
def test_encode_inverts_decode_inside_the_box(i, u):
    space = SPACES[i]
    lo, hi = (np.asarray(b) for b in sp.bounds(space))
    z = lo + np.asarray(u[:space.n_dims]) * (hi - lo)
    sites = DECODE(jnp.asarray(z), space)
    chex.assert_shape([sites.x, sites.theta, sites.beta, sites.member], (space.n_sites,))
    chex.assert_tree_all_finite(sites)
    back = sp.encode(sites, space)
    assert back is not None
    np.testing.assert_allclose(np.asarray(back), z, rtol=1e-12, atol=1e-9)
    again = DECODE(back, space)
    for a, b in zip(jax.tree_util.tree_leaves(again), jax.tree_util.tree_leaves(sites)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-9)
