"""The build-time plan of an inverse model, and the checks of the operator built from it.

A plan (:class:`InversePlan`, numpy) fixes everything that does not change when the gratings
move along their members: which gratings sit on which member, the section-strain source and
inverse element of each member, the stations, the dof numbering, the sequential order and the
output points. :func:`make_plan` builds it for grating layouts, :func:`station_plan` for section
strains given at the stations; the pure jnp operators of :mod:`jifem.inverse.operator` and
:mod:`jifem.inverse.stations` are functions of a plan, and :func:`check_operator` turns their
``ok`` flag into a ValueError outside jit.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jifem._typing import Array
from jifem.frame import Frame, free_dofs, member_axes, member_dofs
from jifem.inverse.elements import (BUILD_COMPILER_OPTIONS, DEFAULT_STATIONS, MIN_STATIONS,
                                    check_element, check_stations, default_stations)
from jifem.inverse.sequential import sequential_blocks, sequential_order
from jifem.section_fits import check_form, cond_limit
from jifem.names import SOLVES
from jifem.sensors import PointSensors, Sites

__all__ = ["SOLVES", "SOURCES", "DEFAULT_ELEMENT", "default_element", "InversePlan", "per_member",
           "make_plan", "station_plan", "check_solve", "output_points", "InverseOperator",
           "check_operator", "is_traced", "at_top_level"]

#: Section-strain sources per member: the two grating fits, or six (or more) gratings per station.
SOURCES = ("end", "distributed", "stations")
#: Element of each grating fit (the element whose strain span is the fit's).
DEFAULT_ELEMENT = {"end": "end", "distributed": "distributed"}


def default_element(form: str, n_stations: int = DEFAULT_STATIONS) -> str:
    """The inverse element of a member whose element is not given: the fit's own for ``"end"``
    and ``"distributed"``; for ``"stations"`` (``n_stations`` stations with six or more gratings
    each) ``"distributed"`` when there are enough stations for it (3), else ``"end"``.

    Raises:
      ValueError: on an unknown section-strain source.
    """
    if form not in SOURCES:
        raise ValueError(f"unknown section-strain source {form!r}; choose from {SOURCES}")
    if form in DEFAULT_ELEMENT:
        return DEFAULT_ELEMENT[form]
    return "distributed" if n_stations >= MIN_STATIONS["distributed"] else "end"


class InversePlan(NamedTuple):
    """Build-time (numpy) description of an inverse model; see :func:`make_plan`.

    Attributes:
      forms: per member section-strain source, ``"end"``, ``"distributed"`` or ``"stations"``.
      elements: per member inverse element, ``"end"`` or ``"distributed"``.
      site_groups: per member, int array of the indices of its gratings.
      station_groups: per member, for ``"stations"`` a tuple of grating-index arrays (one per
        station); otherwise ().
      stations: (n_members, n_stations) default station positions, fractions of L.
      station_mask: (n_members, n_stations) bool, False on padding.
      n_sites: number of gratings.
      dofs, free, n_dof: dof numbering (:func:`jifem.frame.member_dofs`,
        :func:`jifem.frame.free_dofs`).
      solve: ``"global"`` or ``"sequential"``; blocks: sequential steps or None.
      point_member: (n_points,) int; point_x: (n_points,) mm from the member's start node.
      sensor_member: (n_sensors,) int, the member of each point sensor (displacement, rotation;
        :class:`jifem.sensors.PointSensors`), whose readings follow the strains in the input.
      null_dims: per member, the section-strain directions its gratings leave unread (a fit
        under-determined by strains alone, :func:`jifem.section_fits.null_fit`), fixed by the
        point sensors' readings in the solve; () when every fit is determined.
    """

    forms: tuple
    elements: tuple
    site_groups: tuple
    station_groups: tuple
    stations: np.ndarray
    station_mask: np.ndarray
    n_sites: int
    dofs: np.ndarray
    free: np.ndarray
    n_dof: int
    solve: str
    blocks: tuple | None
    point_member: np.ndarray
    point_x: np.ndarray
    sensor_member: np.ndarray = np.zeros(0, int)
    null_dims: tuple = ()

    @property
    def n_sensors(self) -> int:
        """Number of point sensors (readings after the strains in the input)."""
        return int(self.sensor_member.size)

    @property
    def n_null(self) -> int:
        """Section-strain directions left unread by the gratings, over every member."""
        return int(sum(self.null_dims))

    # A plan is a static (hashable) argument of the jitted operator: equal contents, equal plan,
    # so identical models share one compilation.
    def _key(self):
        return _freeze(tuple(self))

    def __hash__(self):
        return hash(self._key())

    def __eq__(self, other):
        return isinstance(other, InversePlan) and self._key() == other._key()

    def __ne__(self, other):
        return not self == other


def _freeze(obj):
    if isinstance(obj, np.ndarray):
        return ("nd", obj.shape, obj.dtype.str, obj.tobytes())
    if isinstance(obj, (tuple, list)):
        return tuple(_freeze(o) for o in obj)
    return obj


def per_member(value, n_members: int, name: str) -> tuple:
    """One entry per member from a name for all, a sequence per member or a {member: entry} dict.

    Raises:
      ValueError: on a missing member or a sequence of the wrong length.
    """
    if isinstance(value, str):
        return (value,) * n_members
    if isinstance(value, dict):
        missing = [m for m in range(n_members) if m not in value]
        if missing:
            raise ValueError(f"{name}: no entry for member(s) {missing}")
        return tuple(value[m] for m in range(n_members))
    value = tuple(value)
    if len(value) != n_members:
        raise ValueError(f"{name}: need one per member ({n_members}), got {len(value)}")
    return value


def make_plan(frame: Frame, sites: Sites, forms, *, elements=None,
              n_stations: int = DEFAULT_STATIONS, points=None, solve: str = "global",
              station_tol: float = 1e-6, sensors: PointSensors | None = None,
              null_dims=None) -> InversePlan:
    """Check the inverse model once and fix its topology (build time, numpy).

    Args:
      frame: inverse frame, one inverse element per member; ``frame.fixed`` gives the supports.
      sites: gratings (concrete ``member``; for ``"stations"`` members also concrete ``x``).
      forms: section-strain source, one name for all members, a sequence per member or a dict
        {member: name}: ``"end"`` (6-parameter fit), ``"distributed"`` (8-parameter fit) or
        ``"stations"`` (gratings grouped by x, at least six per station).
      elements: inverse element per member, in the same ways; None (for all, or for a member)
        takes :func:`default_element`.
      n_stations: stations per element for fitted members (midpoints of n equal cells).
      points: optional output points, a sequence of (member, x_mm).
      solve: ``"global"`` (all members at once) or ``"sequential"`` (the paper's, member by member).
      station_tol: gratings closer than this (mm) share a station.
      sensors: optional displacement and rotation sensors (concrete ``member`` and ``x``); their
        readings follow the strains in the operator's input. With sensors, a fitted member may
        carry fewer gratings than its form's parameters: the directions they leave unread are
        fixed by every reading together (:mod:`jifem.inverse.observability` says whether they
        are).
      null_dims: per member, the section-strain directions its gratings leave unread (default:
        with sensors, the form's parameters minus the member's gratings where that is > 0;
        :func:`jifem.inverse.observability.null_dims` counts a concrete layout's).

    Raises:
      ValueError: unknown names, a member without (enough) gratings, too few stations, points
        or sensors outside their member, or (sequential) members not connected to a support.
    """
    check_solve(solve)
    n_members = frame.n_members
    forms = per_member(forms, n_members, "forms")
    for f in forms:
        if f not in SOURCES:
            raise ValueError(f"unknown section-strain source {f!r}; choose from {SOURCES}")
    member = np.asarray(sites.member, int)
    length = np.asarray(member_axes(frame)[0])
    if member.size and (member.min() < 0 or member.max() >= n_members):
        raise ValueError(f"grating member indices must lie in [0, {n_members - 1}]")
    groups = tuple(np.flatnonzero(member == m) for m in range(n_members))
    has_sensors = sensors is not None and sensors.n_sensors > 0
    station_groups, n_real = [], []
    for m, (f, g) in enumerate(zip(forms, groups)):
        if f == "stations":
            x = np.asarray(sites.x)[g]
            keys = np.round(x / station_tol).astype(np.int64)
            st = tuple(g[keys == k] for k in np.unique(keys))
            small = [float(np.mean(np.asarray(sites.x)[s])) for s in st if s.size < 6]
            if small:
                raise ValueError(f"member {m}: stations at x = {small} mm have fewer than 6 gratings; "
                                 "six per station are needed to get all six section strains")
            station_groups.append(st)
            n_real.append(len(st))
        else:
            n_par = check_form(f)
            if g.size < n_par and not (has_sensors or null_dims is not None):
                raise ValueError(f"member {m}: the {f!r} form needs at least {n_par} gratings on the "
                                 f"member, it has {g.size}")
            station_groups.append(())
            n_real.append(n_stations)
    elements = per_member((None,) * n_members if elements is None else elements, n_members,
                          "elements")
    elements = tuple(check_element(default_element(f, n) if e is None else e)
                     for e, f, n in zip(elements, forms, n_real))
    n_st = max(n_real)
    stations = np.full((n_members, n_st), 0.5)
    mask = np.zeros((n_members, n_st), bool)
    for m in range(n_members):
        if forms[m] == "stations":
            xs = [float(np.mean(np.asarray(sites.x)[s])) / length[m] for s in station_groups[m]]
            check_stations(elements[m], xs)
            stations[m, :len(xs)] = xs
        else:
            stations[m, :n_stations] = check_stations(elements[m], default_stations(n_stations))
        mask[m, :n_real[m]] = True
    sensor_member = np.zeros(0, int)
    if sensors is not None and sensors.n_sensors:
        sm = np.asarray(sensors.member, int)
        sensor_member, _ = output_points(np.stack([sm, np.asarray(sensors.x)], axis=1), length,
                                         "point sensor")
    if null_dims is None:
        null_dims = tuple(0 if f == "stations" else max(check_form(f) - g.size, 0)
                          for f, g in zip(forms, groups)) if has_sensors else ()
    null_dims = tuple(int(k) for k in null_dims)
    if null_dims and len(null_dims) != n_members:
        raise ValueError(f"null_dims: one per member ({n_members}), got {len(null_dims)}")
    if any(k and f == "stations" for k, f in zip(null_dims, forms)):
        raise ValueError("null_dims: a member of six gratings per station has no fit to leave "
                         "under-determined")
    if any(null_dims) and solve == "sequential":
        raise ValueError("a section fit under-determined by its gratings needs the global solve "
                         "(the point sensors fix it together with the other members); give "
                         "solve = \"global\"")
    return InversePlan(forms=forms, elements=elements, site_groups=groups,
                       station_groups=tuple(station_groups), stations=stations, station_mask=mask,
                       n_sites=int(member.size), **_topology(frame, solve, points, length),
                       sensor_member=sensor_member,
                       null_dims=null_dims if any(null_dims) else ())


def station_plan(frame: Frame, elements, stations, *, solve: str = "global",
                 points=None) -> InversePlan:
    """The plan for section strains given at the stations of every member (no gratings).

    Args:
      frame: the inverse frame.
      elements: element name for all members or one per member.
      stations: (n_stations,) or (n_members, n_stations) fractions of L.
      solve: ``"global"`` or ``"sequential"``; points: optional (member, x_mm) sequence.

    Raises:
      ValueError: unknown names, too few stations, points outside their member, or
        (sequential) members not connected to a support.
    """
    check_solve(solve)
    n_members = frame.n_members
    elements = tuple(check_element(k) for k in per_member(elements, n_members, "elements"))
    st = np.asarray(stations, float)
    st = np.broadcast_to(st, (n_members, st.shape[-1]))
    for m in range(n_members):
        check_stations(elements[m], st[m])
    length = np.asarray(member_axes(frame)[0])
    return InversePlan(forms=("stations",) * n_members, elements=elements, site_groups=(),
                       station_groups=(), stations=st, station_mask=np.ones(st.shape, bool),
                       n_sites=0, **_topology(frame, solve, points, length))


def check_solve(solve: str) -> str:
    """Return ``solve``; raise ValueError unless it is one of :data:`SOLVES`."""
    if solve not in SOLVES:
        raise ValueError(f"unknown solve {solve!r}; choose from {SOLVES}")
    return solve


def _topology(frame, solve, points, length) -> dict:
    """The plan's dof numbering, sequential blocks and output points (build time)."""
    dofs = member_dofs(frame)
    blocks = None
    if solve == "sequential":
        blocks = tuple(sequential_blocks(frame, dofs, sequential_order(frame)))
    pm, px = output_points(points, length)
    return dict(dofs=dofs, free=free_dofs(frame), n_dof=frame.n_dof, solve=solve, blocks=blocks,
                point_member=pm, point_x=px)


def output_points(points, length: np.ndarray,
                  what: str = "output point") -> tuple[np.ndarray, np.ndarray]:
    """(member, x) of the output points, checked against the member lengths (mm).

    Args:
      points: None or a sequence of (member, x_mm).
      length: (n_members,) member lengths, mm.

    Returns:
      (point_member (n_points,) int, point_x (n_points,) mm, clipped to [0, L]).

    Raises:
      ValueError: on a bad shape, an unknown member or a point outside its member.
    """
    if points is None or len(points) == 0:
        return np.zeros(0, int), np.zeros(0)
    arr = np.asarray(points, float)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"points must be a sequence of (member, x_mm), got shape {arr.shape}")
    pm, px = arr[:, 0].astype(int), arr[:, 1]
    if pm.min() < 0 or pm.max() >= length.size:
        raise ValueError(f"{'point' if what == 'output point' else what} members must lie in "
                         f"[0, {length.size - 1}]")
    L = length[pm]
    bad = np.flatnonzero((px < -1e-9 * L) | (px > L * (1 + 1e-9)))
    if bad.size:
        raise ValueError(f"{what}(s) {bad.tolist()} lie outside their member (x must be in "
                         "[0, L])")
    return pm, np.clip(px, 0.0, L)


class InverseOperator(NamedTuple):
    """The fixed linear map from the readings (grating strains, then the point sensors' readings)
    to the shape.

    Attributes:
      G: (n_dof, n_sites + n_sensors) nodal dof = G @ readings (global axes; dof 6 i + (u, v, w,
        tx, ty, tz)).
      G_points: (n_points, 6, n_sites + n_sensors) displacements and rotations at the points.
      cond: () scaled condition number of the reduced system (global) or of the worst member
        block (sequential); inf when the frame keeps rigid-body modes.
      fit_cond: (n_members,) scaled condition number of each member's grating fit.
      ok: () bool, every fit and solve regular (check it inside jit;
        :func:`jifem.inverse.operator.build_operator` raises outside).
    """

    G: Array
    G_points: Array
    cond: Array
    fit_cond: Array
    ok: Array


def check_operator(op: InverseOperator, plan: InversePlan) -> InverseOperator:
    """Raise a ValueError naming the cause when ``op`` is not usable (outside jit only)."""
    lim = cond_limit(jnp.asarray(op.G).dtype)
    fc = np.asarray(op.fit_cond)
    bad = np.flatnonzero(~(fc < lim))
    if bad.size:
        m = int(bad[0])
        raise ValueError(
            f"the grating layout of member {m} cannot be solved (section-strain source "
            f"{plan.forms[m]!r}): condition number of the column-scaled sensor matrix is "
            f"{fc[m]:.3g} (limit {lim:.3g}); a layout needs gratings off the axis direction "
            "(some beta != 0) and spread in x")
    if not float(op.cond) < lim and plan.n_null:
        raise ValueError(
            f"the readings do not fix what the gratings leave unread (member(s) "
            f"{[m for m, k in enumerate(plan.null_dims) if k]} carry too few gratings for their "
            "form): jifem.inverse.observability.observability names the unobserved dofs; add "
            "gratings or a point sensor that reads them")
    if not float(op.cond) < lim:
        raise ValueError(
            f"the inverse frame keeps rigid-body modes: the reduced k is singular (scaled condition "
            f"number {float(op.cond):.3g}, limit {lim:.3g}); support it (frame.fixed) so that no "
            f"member can move rigidly{' in the sequential solve' if plan.solve == 'sequential' else ''}")
    if not bool(op.ok):
        raise ValueError("the inverse operator is not finite (non-finite frame data or site "
                         "coordinates?)")
    return op


def is_traced(*args) -> bool:
    """True when any leaf of ``args`` is a tracer (called inside jit, vmap or grad)."""
    return any(isinstance(a, jax.core.Tracer) for a in jax.tree_util.tree_leaves(args))


def at_top_level(fn, plan: InversePlan, *args):
    """fn(plan, *args), compiled once per plan with cheap XLA options unless already traced
    (``compiler_options`` are only allowed on a top-level jit)."""
    if is_traced(args):
        return fn(plan, *args)
    return _jitted(fn)(plan, *args)


@functools.lru_cache(maxsize=None)
def _jitted(fn):
    return jax.jit(fn, static_argnums=0, compiler_options=BUILD_COMPILER_OPTIONS)
