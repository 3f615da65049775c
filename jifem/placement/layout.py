"""Layout parametrisation of the placement search (docs/reference.md section 5, paper eq. 24).

A layout of m gratings on one member is the search vector z = (x_1..x_m, theta_1..theta_m)
(mm, rad; 2 m dimensions) plus a discrete choice of which rows carry the tilted gratings
(beta = 45 deg; the others sit at beta = 0). The paper puts exactly one grating at 45 deg.

The discrete choice is handled exactly, not by rounding a continuous beta: the objective
evaluates every choice (vmapped) and keeps the best, and :func:`best_choice` reports which.
Because the paper's gap depends on the order of the rows, a choice is a set of row indices.
Criteria that do not depend on the row order (all but the gap) give the same optimum for every
choice (swap two rows of any layout: the search box is the same for every row), so for them one
choice is exact and m times cheaper (``order_invariant`` in the registry).

Defaults (paper): x in [L/5, 4L/5], theta in [-180, 180] deg, one grating at 45 deg. The bounds,
the counts and a minimum spacing between gratings are parameters.

With ``free_beta`` every grating's angle is a search variable too, bounded (default [0, 90] deg):
z = (x_1..x_m, theta_1..theta_m, beta_1..beta_m), 3 m dimensions, and there is a single
"choice" (no tilted rows to choose).
"""

from __future__ import annotations

import dataclasses
import itertools
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from jifem import paper
from jifem._typing import Array, ArrayLike
from jifem.sensors import Sites


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class LayoutSpace:
    """Search space of a layout.

    Attributes:
      n_sensors: m, number of gratings (static).
      n_tilted: number of gratings at ``beta_tilted`` (static; paper: 1).
      length: member length L, mm.
      x_bounds: (2,) axial bounds, mm (paper: L/5, 4L/5).
      theta_bounds: (2,) circumferential bounds, rad (paper: -pi, pi).
      beta_tilted: angle of the tilted gratings, rad (paper: pi/4).
      beta_axial: angle of the other gratings, rad (paper: 0).
      radius: member outer radius R, mm (arc length for the spacing).
      min_spacing: smallest distance between two gratings on the surface, mm; a layout that
        violates it is infeasible (worst value). 0: no constraint.
      free_beta: every grating's angle is a search variable in ``beta_bounds`` (static;
        ``n_tilted`` is then 0 and the two fixed angles are unused).
      beta_bounds: (2,) bounds of a free angle, rad.
    """

    n_sensors: int = dataclasses.field(metadata=dict(static=True))
    n_tilted: int = dataclasses.field(metadata=dict(static=True))
    length: Array
    x_bounds: Array
    theta_bounds: Array
    beta_tilted: Array
    beta_axial: Array
    radius: Array
    min_spacing: Array
    free_beta: bool = dataclasses.field(default=False, metadata=dict(static=True))
    beta_bounds: Array | None = None

    @property
    def n_dims(self) -> int:
        return (3 if self.free_beta else 2) * self.n_sensors


def layout_space(n_sensors: int, *, length: float = paper.LENGTH, radius: float = paper.RADIUS,
                 x_bounds_over_L: tuple[float, float] = (0.2, 0.8),
                 theta_bounds_deg: tuple[float, float] = (-180.0, 180.0),
                 n_tilted: int = 1, beta_tilted_deg: float = 45.0, beta_axial_deg: float = 0.0,
                 min_spacing: float = 0.0, free_beta: bool = False,
                 beta_bounds_deg: tuple[float, float] = (0.0, 90.0)) -> LayoutSpace:
    """Build a :class:`LayoutSpace` (defaults: the paper's constraints, eq. 24).

    Args:
      n_sensors: number of gratings m (>= 1).
      length: member length L, mm. radius: outer radius R, mm.
      x_bounds_over_L: axial bounds as fractions of L.
      theta_bounds_deg: circumferential bounds, degrees.
      n_tilted: number of gratings at ``beta_tilted_deg`` (0 <= n_tilted <= n_sensors).
      beta_tilted_deg, beta_axial_deg: the two grating angles, degrees.
      min_spacing: minimum surface distance between gratings, mm (0: none).
      free_beta: search every grating's angle in ``beta_bounds_deg`` (``n_tilted`` must be 0
        or is ignored: pass 0).
      beta_bounds_deg: bounds of a free angle, degrees (default 0 to 90).

    Raises:
      ValueError: on empty or inverted bounds or impossible counts.
    """
    if n_sensors < 1:
        raise ValueError(f"n_sensors must be >= 1, got {n_sensors}")
    if not 0 <= n_tilted <= n_sensors:
        raise ValueError(f"n_tilted must lie in [0, {n_sensors}], got {n_tilted}")
    lo, hi = x_bounds_over_L
    if not 0.0 <= lo < hi <= 1.0:
        raise ValueError(f"x bounds must satisfy 0 <= lower < upper <= 1 (fractions of L), got "
                         f"{x_bounds_over_L}")
    tlo, thi = theta_bounds_deg
    if not tlo < thi:
        raise ValueError(f"theta bounds must satisfy lower < upper, got {theta_bounds_deg}")
    if min_spacing < 0:
        raise ValueError(f"min_spacing must be >= 0 mm, got {min_spacing}")
    blo, bhi = beta_bounds_deg
    if free_beta and not blo < bhi:
        raise ValueError(f"beta bounds must satisfy lower < upper, got {beta_bounds_deg}")
    if free_beta:
        n_tilted = 0
    f = jnp.result_type(float)
    return LayoutSpace(
        n_sensors=int(n_sensors), n_tilted=int(n_tilted), length=jnp.asarray(length, f),
        x_bounds=jnp.asarray([lo * length, hi * length], f),
        theta_bounds=jnp.deg2rad(jnp.asarray([tlo, thi], f)),
        beta_tilted=jnp.deg2rad(jnp.asarray(beta_tilted_deg, f)),
        beta_axial=jnp.deg2rad(jnp.asarray(beta_axial_deg, f)),
        radius=jnp.asarray(radius, f), min_spacing=jnp.asarray(min_spacing, f),
        free_beta=bool(free_beta), beta_bounds=jnp.deg2rad(jnp.asarray([blo, bhi], f)))


def bounds(space: LayoutSpace) -> tuple[Array, Array]:
    """Box of the search vector z = (x (m,), theta (m,)[, beta (m,)]): (lower, upper), each
    (n_dims,)."""
    m = space.n_sensors
    blocks = [space.x_bounds, space.theta_bounds] + ([space.beta_bounds] if space.free_beta else [])
    lower = jnp.concatenate([jnp.full((m,), b[0]) for b in blocks])
    upper = jnp.concatenate([jnp.full((m,), b[1]) for b in blocks])
    return lower, upper


def tilt_choices(space: LayoutSpace) -> np.ndarray:
    """Every choice of tilted rows: int array (n_choices, n_tilted), lexicographic order.

    With one tilted grating, choice c puts row c at 45 deg.
    """
    combos = list(itertools.combinations(range(space.n_sensors), space.n_tilted))
    return np.asarray(combos, dtype=np.int32).reshape(len(combos), space.n_tilted)


def choice_betas(space: LayoutSpace) -> Array:
    """Grating angles of every choice: (n_choices, m), rad."""
    combos = tilt_choices(space)
    mask = np.zeros((combos.shape[0], space.n_sensors), bool)
    for c, rows in enumerate(combos):
        mask[c, rows] = True
    return jnp.where(jnp.asarray(mask), space.beta_tilted, space.beta_axial)


def decode(z: ArrayLike, space: LayoutSpace, choice: ArrayLike = 0) -> Sites:
    """Sites of search vector ``z`` with tilt choice ``choice``.

    Args:
      z: (n_dims,) (x in mm, theta in rad[, beta in rad with ``free_beta``]).
      space: the :class:`LayoutSpace`.
      choice: int index into :func:`tilt_choices` (may be traced; unused with ``free_beta``).

    Returns:
      :class:`~jifem.sensors.Sites` on member 0, rows in order.
    """
    z = jnp.asarray(z)
    m = space.n_sensors
    if space.free_beta:
        beta = z[2 * m:3 * m]
    else:
        beta = choice_betas(space).astype(z.dtype)[choice]
    return Sites(x=z[:m], theta=z[m:2 * m], beta=beta, member=jnp.zeros((m,), jnp.int32))


def min_distance(z: ArrayLike, space: LayoutSpace) -> Array:
    """Smallest surface distance between two gratings, mm: sqrt(dx^2 + (R dtheta)^2).

    dtheta is wrapped to [-pi, pi]. +inf for a single grating.
    """
    z = jnp.asarray(z)
    m = space.n_sensors
    if m < 2:
        return jnp.asarray(jnp.inf, z.dtype)
    x, th = z[:m], z[m:2 * m]
    j, k = np.triu_indices(m, 1)
    dth = jnp.angle(jnp.exp(1j * (th[j] - th[k])))
    return jnp.min(jnp.sqrt((x[j] - x[k]) ** 2 + (space.radius * dth) ** 2))


def feasible(z: ArrayLike, space: LayoutSpace) -> Array:
    """Bool: the layout respects ``min_spacing`` (always True when it is 0)."""
    return (space.min_spacing <= 0) | (min_distance(z, space) >= space.min_spacing)


ValueFn = Callable[[Sites], Array]  # layout -> () criterion value


def choice_values(value_fn: ValueFn, z: ArrayLike, space: LayoutSpace) -> Array:
    """Criterion at every tilt choice: (n_choices,), vmapped."""
    n = tilt_choices(space).shape[0]
    return jax.vmap(lambda c: value_fn(decode(z, space, c)))(jnp.arange(n))


def _as_cost(values: Array, sense: str) -> Array:
    if sense not in ("max", "min"):
        raise ValueError(f"sense must be 'max' or 'min', got {sense!r}")
    cost = -values if sense == "max" else values
    return jnp.where(jnp.isfinite(cost), cost, jnp.inf)


def best_choice(value_fn: ValueFn, z: ArrayLike, space: LayoutSpace, sense: str,
                all_choices: bool = True) -> tuple[Array, Array]:
    """Best tilt choice of ``z`` and its criterion value (NaN counts as worst).

    Args:
      value_fn: Sites -> () criterion.
      z: (n_dims,) search vector.
      space: the space.
      sense: "max" or "min".
      all_choices: False: only choice 0 (exact for order-invariant criteria).

    Returns:
      (choice index (), value ()); the value is the worst (-inf or +inf) if infeasible.
    """
    if all_choices:
        vals = choice_values(value_fn, z, space)
    else:
        vals = value_fn(decode(z, space, 0))[None]
    cost = _as_cost(vals, sense)
    c = jnp.argmin(cost)
    worst = -jnp.inf if sense == "max" else jnp.inf
    ok = feasible(z, space) & jnp.isfinite(cost[c])
    return c, jnp.where(ok, vals[c], worst)


def make_objective(value_fn: ValueFn, space: LayoutSpace, sense: str,
                   all_choices: bool = True) -> Callable[[Array], Array]:
    """PSO objective (minimise) of a criterion: best over tilt choices, infeasible -> +inf.

    Args:
      value_fn: Sites -> () criterion value.
      space: the :class:`LayoutSpace`.
      sense: "max" (negated here) or "min".
      all_choices: evaluate every tilt choice (True) or only choice 0.

    Returns:
      f(z) with z (n_dims,) -> () cost; +inf where infeasible or non-finite.
    """
    _as_cost(jnp.zeros(()), sense)  # validate sense

    def objective(z):
        if all_choices:
            vals = choice_values(value_fn, z, space)
        else:
            vals = value_fn(decode(z, space, 0))[None]
        cost = jnp.min(_as_cost(vals, sense))
        return jnp.where(feasible(z, space), cost, jnp.inf)

    return objective


def layout_rows(sites: Sites, length: float) -> list[list[float]]:
    """Rows [x/L, theta_deg, beta_deg] of a layout, as the paper prints them."""
    x = np.asarray(sites.x) / float(length)
    th = np.rad2deg(np.asarray(sites.theta))
    be = np.rad2deg(np.asarray(sites.beta))
    return [[float(a), float(b), float(c)] for a, b, c in zip(x, th, be)]
