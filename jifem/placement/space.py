"""The layout space of a placement search: gratings on the members of an inverse frame.

One space for every structure: the paper's tube is a frame of one member. (docs/reference.md
section 5, paper eq. 24.)

A frame layout is rows (member, x, theta, beta): member an index of the inverse frame, x from
the member's first node (mm), theta and beta in rad. A :class:`LayoutSpace` fixes everything
discrete about it: which members carry gratings and how many each (the member assignment), each
member's axial bounds and its tilt rule (the first ``n_tilted`` rows of a member sit at
``beta_tilted``, the others at ``beta_axial``: exact for criteria that do not depend on the row
order within a member). The search vector is z = (x (n,), theta (n,)) with every grating's x in
its own member's box. With ``free_beta`` every grating's angle is a search variable too, z = (x
(n,), theta (n,), beta (n,)) with beta in ``beta_bounds``, and there is no tilt rule.

Which rows carry the tilted gratings is a discrete choice. Criteria that do not depend on the row
order (all but the paper's gap) give the same optimum for every choice, so choice 0 (the first
``n_tilted`` rows of each member) is exact for them; for the gap every choice is evaluated
(:func:`choice_values`, :func:`best_choice`) or searched as one more coordinate
(:func:`slot_bounds`, :func:`make_slot_objective`: one evaluation per particle instead of one per
choice). A minimum surface distance between two gratings of the same member (``min_spacing``,
mm; sqrt(dx^2 + (R dtheta)^2)) makes a layout infeasible (worst value) when violated.

The member assignment is discrete and handled exactly: :func:`count_splits` enumerates every
vector of counts per member (each at least its minimum, summing to the total) and
:func:`layout_spaces` gives one space per vector; a search runs each. Every inverse member fits its
section strains from its own gratings, so each needs at least its form's parameter count (6 for
"end", 8 for "distributed"): the default minimum.

:func:`decode` clips every x into its member's bounds, so a decoded layout never leaves its
members, whatever z is.

Point sensors (displacement, rotation; docs/sensor-kinds.md) are searched beside the gratings:
each :class:`PointSpec` (a kind, its direction and sigma, the members it may sit on) adds one
coordinate to z, its x along its member (mm, in ``sensor_box``), after the gratings'. Its member
is discrete like a grating's: :func:`layout_spaces` gives one space per member of every sensor
(:func:`sensor_assignments`) and count split of the gratings; :func:`decode_sensors` gives the
:class:`~jifem.sensors.PointSensors` of z.
"""

from __future__ import annotations

import dataclasses
import itertools
from typing import Callable, NamedTuple

import chex
import jax
import jax.numpy as jnp
import numpy as np

from jifem._typing import Array, ArrayLike
from jifem.frame import Frame, member_axes, member_properties
from jifem.placement.problem import tube_frame
from jifem.section_fits import FORMS
from jifem.sensors import (SENSOR_KINDS, SENSOR_SIGMA, STRAIN_SIGMA, PointSensors, Sites,
                           make_point_sensors, make_sites)

__all__ = ["LayoutSpace", "PointSpec", "point_specs", "count_splits", "sensor_assignments", "layout_spaces", "tube_space", "bounds", "tilt_choices",
           "n_choices", "choice_betas", "decode", "min_distance", "feasible", "as_cost",
           "choice_values", "best_choice", "make_objective", "make_fixed_cost",
           "make_fixed_pieces", "slot_bounds", "slot_of", "make_slot_objective", "periodic_mask",
           "encode", "layout_rows", "sites_from_rows", "sort_by_member", "decode_sensors",
           "space_sensors", "sensor_rows"]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class LayoutSpace:
    """Search space of a layout with a fixed count per member.

    Attributes:
      members: inverse member index of each carrying member (static), in row order.
      counts: gratings on each of ``members`` (static).
      n_tilted: tilted gratings on each of ``members`` (static).
      length: (n_carrying,) member lengths L, mm.
      x_segments: (n_carrying, K, 2) the axial intervals each carrying member allows, mm from
        its start: one per piece (the stretch between two joints,
        :func:`jifem.io.model_forward.member_pieces`), padded with empty ones.
      x_starts: (n_carrying, K) where each interval starts in the search coordinate: a
        member's intervals laid end to end from its first interval's lower bound (padding:
        +inf). With one piece the coordinate is x itself.
      theta_bounds: (2,) circumferential bounds, rad.
      beta_tilted, beta_axial: the two grating angles, rad (unused with ``free_beta``).
      free_beta: every grating's angle is a search variable in ``beta_bounds`` (static;
        ``n_tilted`` is then all zeros).
      beta_bounds: (2,) bounds of a free angle, rad.
      radius: (n_carrying,) outer radius R of each carrying member, mm (arc length of the
        spacing).
      min_spacing: () smallest surface distance between two gratings of one member, mm; a
        layout that violates it is infeasible. 0: no constraint.
      sensor_members: inverse member of each searched point sensor (static; () without).
      sensor_kinds: kind of each (names of :data:`jifem.sensors.SENSOR_KINDS`, static).
      sensor_box: (n_point, 2) each sensor's x bounds along its member, mm.
      sensor_direction: (n_point, 3) unit direction read, global axes.
      sensor_sigma: (n_point,) one standard deviation of its reading, mm or rad.
    """

    members: tuple = dataclasses.field(metadata=dict(static=True))
    counts: tuple = dataclasses.field(metadata=dict(static=True))
    n_tilted: tuple = dataclasses.field(metadata=dict(static=True))
    length: Array
    x_segments: Array
    x_starts: Array
    theta_bounds: Array
    beta_tilted: Array
    beta_axial: Array
    free_beta: bool = dataclasses.field(default=False, metadata=dict(static=True))
    beta_bounds: Array | None = None
    radius: Array | None = None
    min_spacing: Array | None = None
    sensor_members: tuple = dataclasses.field(default=(), metadata=dict(static=True))
    sensor_kinds: tuple = dataclasses.field(default=(), metadata=dict(static=True))
    sensor_box: Array | None = None
    sensor_direction: Array | None = None
    sensor_sigma: Array | None = None

    @property
    def n_sensors(self) -> int:
        return self.n_sites

    @property
    def n_point(self) -> int:
        """Searched point sensors (displacement, rotation): their x are z's last coordinates."""
        return len(self.sensor_members)

    @property
    def n_sites(self) -> int:
        return int(sum(self.counts))

    @property
    def n_dims(self) -> int:
        return (3 if self.free_beta else 2) * self.n_sites + self.n_point

    def site_member(self) -> np.ndarray:
        """(n_sites,) inverse member of every row (numpy)."""
        return np.repeat(np.asarray(self.members, np.int32), self.counts)

    def site_group(self) -> np.ndarray:
        """(n_sites,) index into ``members`` of every row (numpy)."""
        return np.repeat(np.arange(len(self.members)), self.counts)


class PointSpec(NamedTuple):
    """One searched point sensor: what it reads and where it may go (build time).

    Attributes:
      kind: "displacement" or "rotation" (:data:`jifem.sensors.SENSOR_KINDS`).
      direction: (3,) direction read in global axes (a displacement's component, a rotation's
        axis); normalised.
      sigma: one standard deviation of its reading, mm or rad (> 0).
      members: inverse members it may sit on (None: every member).
      x_bounds_over_L: (lo, hi) its x bounds as fractions of its member's length (default the
        whole member: a laser or an inclinometer is not kept off the joints).
      name: its name (a strain file's column), for outputs.
    """

    kind: str
    direction: tuple
    sigma: float
    members: tuple | None = None
    x_bounds_over_L: tuple = (0.0, 1.0)
    name: str = ""


def point_specs(request, problem, templates: PointSensors | None = None,
                template_names=(), dofs=(0, 1, 2)) -> list[PointSpec]:
    """The :class:`PointSpec` of ``{kind: count}`` searched sensors (build time).

    Sensor i of a kind copies the i-th of ``templates`` of that kind (a model file's
    ``[[sensors]]``: its direction, sigma and name; any member), when there is one; otherwise it
    takes the defaults (docs/sensor-kinds.md): sigma :data:`jifem.sensors.SENSOR_SIGMA` of
    its kind; the direction of a displacement sensor the global axis, among ``dofs`` (the
    translations the evaluation points report), whose forward values at the points are largest
    (RMS over the points and load cases, ``problem.reference``); of a rotation sensor the same
    for the rotations (theta_x, theta_y, theta_z); any member.

    Raises:
      ValueError: an unknown kind or a count < 0.
    """
    out = []
    ref = np.asarray(problem.reference)  # (n_shapes, n_points, 6)
    scale = np.asarray(problem.load_scale)
    for kind, count in dict(request).items():
        if kind not in SENSOR_KINDS:
            raise ValueError(f"unknown sensor kind {kind!r}; choose from {list(SENSOR_KINDS)}")
        if int(count) != count or count < 0:
            raise ValueError(f"{kind}: the number of sensors must be an integer >= 0, got "
                             f"{count!r}")
        k = SENSOR_KINDS.index(kind)
        rows = ([] if templates is None else
                [i for i in range(templates.n_sensors) if int(templates.kind[i]) == k])
        for j in range(int(count)):
            if j < len(rows):
                i = rows[j]
                out.append(PointSpec(kind, tuple(np.asarray(templates.direction[i], float)),
                                     float(templates.sigma[i]), None,
                                     name=template_names[i] if template_names else f"{kind}{j}"))
                continue
            comp = [d for d in range(3)] if kind == "rotation" else [
                d for d in dofs if d < 3] or [0, 1, 2]
            off = 3 if kind == "rotation" else 0
            rms = [float(np.sqrt(np.mean((ref[problem.load_shape][..., off + c]
                                          * scale[:, None]) ** 2))) for c in comp]
            d = np.zeros(3)
            d[comp[int(np.argmax(rms))]] = 1.0
            out.append(PointSpec(kind, tuple(d), SENSOR_SIGMA[kind], name=f"{kind}{j}"))
    return out


def sensor_assignments(frame: Frame, specs) -> list[tuple[int, ...]]:
    """Every choice of member per searched sensor (build time): the product of each spec's
    allowed members; [()] without sensors.

    Raises:
      ValueError: a spec naming a member the frame does not have.
    """
    per = []
    for i, spec in enumerate(specs):
        members = list(range(frame.n_members)) if spec.members is None else [
            int(m) for m in spec.members]
        bad = [m for m in members if not 0 <= m < frame.n_members]
        if bad or not members:
            raise ValueError(f"point sensor {spec.name or i}: members {members} must lie in "
                             f"0..{frame.n_members - 1}")
        per.append(members)
    return [tuple(c) for c in itertools.product(*per)]


def count_splits(total: int, min_counts, max_counts=None) -> list[tuple[int, ...]]:
    """Every vector of counts c with min_counts <= c <= max_counts and sum(c) = total, in
    lexicographic order (build time).

    Raises:
      ValueError: if no vector exists.
    """
    lo = [int(v) for v in min_counts]
    hi = [total] * len(lo) if max_counts is None else [int(v) for v in max_counts]
    spare = int(total) - sum(lo)
    if spare < 0 or any(h < v for v, h in zip(lo, hi)):
        raise ValueError(f"{total} gratings cannot be split over {len(lo)} member(s) with at "
                         f"least {lo} each (the members' forms need that many)")
    out = []
    for extra in itertools.product(*[range(min(h - v, spare) + 1) for v, h in zip(lo, hi)]):
        if sum(extra) == spare:
            out.append(tuple(v + e for v, e in zip(lo, extra)))
    if not out:
        raise ValueError(f"{total} gratings cannot be split over the members within {lo}..{hi}")
    return out


def _per_member(value, members, name, cast):
    if isinstance(value, dict):
        return [cast(value.get(m, value.get("default"))) for m in members]
    if np.ndim(value) == 0 or (name == "x_bounds_over_L" and np.ndim(value) == 1):
        return [cast(value)] * len(members)
    value = list(value)
    if len(value) != len(members):
        raise ValueError(f"{name}: need one entry per carrying member ({len(members)}), got "
                         f"{len(value)}")
    return [cast(v) for v in value]


def layout_spaces(frame: Frame, forms, n_gratings: int, *, members=None, min_counts=None,
                  max_counts=None, x_bounds_over_L=(0.2, 0.8),
                  theta_bounds_deg=(-180.0, 180.0), n_tilted=1, beta_tilted_deg: float = 45.0,
                  beta_axial_deg: float = 0.0, free_beta: bool = False,
                  beta_bounds_deg=(0.0, 90.0), pieces=None,
                  min_spacing: float = 0.0, point_sensors=()) -> list[LayoutSpace]:
    """One :class:`LayoutSpace` per split of ``n_gratings`` over the carrying members (and,
    with ``point_sensors``, per choice of member of every searched point sensor).

    Args:
      frame: the inverse frame. forms: its members' forms (one name, or one per member).
      n_gratings: total number of gratings.
      members: inverse members that carry gratings (default all). Every member of the inverse
        frame fits its section strains from its own gratings, so a member left out makes the
        inverse model unsolvable; the argument exists for frames whose other members are fitted
        otherwise, and is checked against the forms.
      min_counts, max_counts: per carrying member (a number, a sequence or a {member: n} dict);
        default minimum the form's parameter count, no maximum.
      x_bounds_over_L: axial bounds as fractions of each piece's length (of each member's L
        where it is one piece), (lo, hi) for all or one pair per carrying member.
      theta_bounds_deg: circumferential bounds, deg.
      n_tilted: tilted gratings per carrying member (number, sequence or dict; paper: 1).
      beta_tilted_deg, beta_axial_deg: the two grating angles, deg.
      free_beta: search every grating's angle in ``beta_bounds_deg`` instead of the tilt rule
        (``n_tilted`` is then ignored).
      beta_bounds_deg: bounds of a free angle, deg (default 0 to 90).
      pieces: per inverse member, its pieces' boundaries (0, joints..., L), mm (default: each
        member one piece; :func:`jifem.io.model_forward.model_pieces`). A member cut at
        joints allows the bounds on every piece: a grating keeps off the joints.
      min_spacing: minimum surface distance between two gratings of one member, mm (0: none).
      point_sensors: :class:`PointSpec` of each searched point sensor (:func:`point_specs`);
        each adds its x along its member to z.

    Raises:
      ValueError: an unknown member or form, bounds outside [0, 1] or inverted, a member the
        forms need but that carries nothing, impossible counts, inverted beta bounds, a point
        sensor of an unknown kind, zero direction, sigma <= 0 or bounds outside [0, 1].
    """
    n_members = frame.n_members
    forms = (forms,) * n_members if isinstance(forms, str) else tuple(forms)
    if len(forms) != n_members or any(f not in FORMS for f in forms):
        raise ValueError(f"forms: need one of {sorted(FORMS)} per member ({n_members}), got "
                         f"{forms}")
    members = list(range(n_members)) if members is None else [int(m) for m in members]
    bad = [m for m in members if not 0 <= m < n_members]
    if bad or len(set(members)) != len(members):
        raise ValueError(f"members {members}: member indices must be distinct, 0 to "
                         f"{n_members - 1}")
    left = [m for m in range(n_members) if m not in members]
    if left:
        raise ValueError(f"member(s) {left} carry no gratings, but the inverse model fits every "
                         "member's section strains from its own gratings")
    lo_c = ([FORMS[forms[m]] for m in members] if min_counts is None
            else _per_member(min_counts, members, "min_counts", int))
    lo_c = [max(c, FORMS[forms[m]]) for c, m in zip(lo_c, members)]
    hi_c = None if max_counts is None else _per_member(max_counts, members, "max_counts", int)
    xb = np.asarray(_per_member(x_bounds_over_L, members, "x_bounds_over_L",
                                lambda v: tuple(map(float, v))), float)
    if np.any(xb[:, 0] < 0) or np.any(xb[:, 1] > 1) or np.any(xb[:, 0] >= xb[:, 1]):
        raise ValueError(f"x bounds must satisfy 0 <= lower < upper <= 1 (fractions of L), got "
                         f"{xb.tolist()}")
    tlo, thi = theta_bounds_deg
    if not tlo < thi:
        raise ValueError(f"theta bounds must satisfy lower < upper, got {theta_bounds_deg}")
    blo, bhi = beta_bounds_deg
    if free_beta and not blo < bhi:
        raise ValueError(f"beta bounds must satisfy lower < upper, got {beta_bounds_deg}")
    if not min_spacing >= 0:
        raise ValueError(f"min_spacing must be >= 0 mm, got {min_spacing}")
    radius = [float(member_properties(frame, m)[0].R) for m in members]
    tilt = ([0] * len(members) if free_beta
            else _per_member(n_tilted, members, "n_tilted", int))
    length = np.asarray(member_axes(frame, np)[0])[members]
    segments, starts = _segments(frame, members, xb, pieces)
    f = jnp.result_type(float)
    specs = list(point_sensors)
    for i, spec in enumerate(specs):  # the checks of make_point_sensors, naming the sensor
        lo, hi = spec.x_bounds_over_L
        if not 0 <= lo < hi <= 1:
            raise ValueError(f"point sensor {spec.name or i}: x bounds must satisfy 0 <= lower "
                             f"< upper <= 1 (fractions of L), got {spec.x_bounds_over_L}")
        make_point_sensors(spec.kind, 0, 0.0, spec.direction, spec.sigma)
    all_length = np.asarray(member_axes(frame, np)[0])
    point = {}
    if specs:
        ps = make_point_sensors([s.kind for s in specs], 0, np.zeros(len(specs)),
                                [s.direction for s in specs], [s.sigma for s in specs])
        point = dict(sensor_kinds=tuple(s.kind for s in specs),
                     sensor_direction=jnp.asarray(ps.direction, f),
                     sensor_sigma=jnp.asarray(ps.sigma, f))
    spaces = []
    for sensor_members, counts in itertools.product(sensor_assignments(frame, specs),
                                                    count_splits(n_gratings, lo_c, hi_c)):
        if any(not 0 <= t <= c for t, c in zip(tilt, counts)):
            raise ValueError(f"n_tilted {tilt} must lie in [0, count] per member (counts {counts})")
        box = {}
        if specs:
            box = dict(sensor_members=tuple(sensor_members), sensor_box=jnp.asarray(
                [[sp_.x_bounds_over_L[0] * all_length[m], sp_.x_bounds_over_L[1] * all_length[m]]
                 for sp_, m in zip(specs, sensor_members)], f), **point)
        spaces.append(LayoutSpace(
            members=tuple(members), counts=tuple(counts), n_tilted=tuple(tilt),
            length=jnp.asarray(length, f), x_segments=jnp.asarray(segments, f),
            x_starts=jnp.asarray(starts, f),
            theta_bounds=jnp.deg2rad(jnp.asarray([tlo, thi], f)),
            beta_tilted=jnp.deg2rad(jnp.asarray(beta_tilted_deg, f)),
            beta_axial=jnp.deg2rad(jnp.asarray(beta_axial_deg, f)), free_beta=bool(free_beta),
            beta_bounds=jnp.deg2rad(jnp.asarray([blo, bhi], f)),
            radius=jnp.asarray(radius, f), min_spacing=jnp.asarray(min_spacing, f), **box))
    return spaces


def tube_space(n_sensors: int, form: str = "end", *, frame: Frame | None = None,
               **options) -> LayoutSpace:
    """The layout space of ``n_sensors`` gratings on a one-member frame (default: the paper's
    tube, :func:`jifem.placement.problem.tube_frame`); ``options`` as :func:`layout_spaces`
    (defaults: the paper's constraints, eq. 24: x in [L/5, 4L/5], theta in [-180, 180] deg, one
    grating at 45 deg).

    Raises:
      ValueError: as :func:`layout_spaces` (e.g. fewer gratings than the form's parameters).
    """
    frame = tube_frame() if frame is None else frame
    if frame.n_members != 1:
        raise ValueError(f"tube_space: a frame of one member, got {frame.n_members}")
    (space,) = layout_spaces(frame, form, int(n_sensors), **options)
    return space


def _segments(frame: Frame, members, xb, pieces) -> tuple[np.ndarray, np.ndarray]:
    """(x_segments (n_carrying, K, 2), x_starts (n_carrying, K)) of :class:`LayoutSpace`."""
    L = np.asarray(member_axes(frame, np)[0])
    pieces = [(0.0, float(v)) for v in L] if pieces is None else list(pieces)
    if len(pieces) != frame.n_members:
        raise ValueError(f"pieces: need one (0, ..., L) per member ({frame.n_members}), got "
                         f"{len(pieces)}")
    per = []
    for (lo, hi), m in zip(xb, members):
        p = np.asarray(pieces[m], float)
        per.append(np.stack([p[:-1] + lo * np.diff(p), p[:-1] + hi * np.diff(p)], -1))
    K = max(len(s) for s in per)
    segments = np.zeros((len(per), K, 2))
    starts = np.full((len(per), K), np.inf)
    for i, seg in enumerate(per):
        segments[i, :len(seg)] = seg
        segments[i, len(seg):] = seg[-1, 1]
        width = seg[:, 1] - seg[:, 0]
        starts[i, :len(seg)] = seg[0, 0] + np.concatenate([[0.0], np.cumsum(width[:-1])])
    return segments, starts


def _x_box(space: LayoutSpace) -> tuple[Array, Array]:
    """(lower, upper) of each carrying member's search coordinate of x, mm."""
    width = jnp.sum(space.x_segments[..., 1] - space.x_segments[..., 0], axis=-1)
    return space.x_starts[:, 0], space.x_starts[:, 0] + width


def _x_of(t: Array, space: LayoutSpace, g: Array) -> Array:
    """x (mm along the member) of search coordinates ``t`` of rows in groups ``g``: clipped
    into the member's box, then mapped interval by interval (slope 1). The clip passes the
    gradient straight through (dx/dt = 1 on the box's edge too, where ``jnp.clip``'s is 1/2):
    the searches keep t in the box, and a max-min step at a grating on the edge sees the
    criterion's own slope."""
    lo, hi = _x_box(space)
    t = jnp.clip(jax.lax.stop_gradient(t), lo[g], hi[g]) + (t - jax.lax.stop_gradient(t))  # exact
    if space.x_segments.shape[1] == 1:
        return t
    starts = space.x_starts[g]
    k = jnp.sum(t[:, None] >= starts[:, 1:], axis=1)
    rows = jnp.arange(t.shape[0])
    return space.x_segments[g][rows, k, 0] + t - starts[rows, k]


def _t_of(x: np.ndarray, space: LayoutSpace, g: np.ndarray) -> np.ndarray:
    """Inverse of :func:`_x_of` (numpy): an x between intervals goes to the nearest one."""
    seg, starts = np.asarray(space.x_segments), np.asarray(space.x_starts)
    if seg.shape[1] == 1:
        return np.asarray(x, float)
    out = np.empty(len(x))
    for i, (xi, gi) in enumerate(zip(np.asarray(x, float), g)):
        ok = np.isfinite(starts[gi])
        lo, hi = seg[gi, ok, 0], seg[gi, ok, 1]
        dist = np.maximum(lo - xi, 0.0) + np.maximum(xi - hi, 0.0)
        k = int(np.argmin(dist))
        out[i] = starts[gi, k] + np.clip(xi, lo[k], hi[k]) - lo[k]
    return out


def bounds(space: LayoutSpace) -> tuple[Array, Array]:
    """Box of z = (x (n,), theta (n,)[, beta (n,)][, sensor x (n_point,)]): (lower, upper),
    each (n_dims,); x's search coordinate in each row's member (mm: x itself on a member of one
    piece, else its allowed intervals laid end to end), theta and beta in rad, each point
    sensor's x along its member in ``sensor_box`` (mm)."""
    g = jnp.asarray(space.site_group())
    n = space.n_sites
    xlo, xhi = _x_box(space)
    angles = [space.theta_bounds] + ([space.beta_bounds] if space.free_beta else [])
    lower = jnp.concatenate([xlo[g]] + [jnp.full((n,), b[0]) for b in angles])
    upper = jnp.concatenate([xhi[g]] + [jnp.full((n,), b[1]) for b in angles])
    if space.n_point:
        lower = jnp.concatenate([lower, space.sensor_box[:, 0].astype(lower.dtype)])
        upper = jnp.concatenate([upper, space.sensor_box[:, 1].astype(upper.dtype)])
    return lower, upper


def tilt_choices(space: LayoutSpace) -> np.ndarray:
    """Every choice of tilted rows: int array (n_choices, total tilted), row indices, each
    member's combinations in lexicographic order (the first member's varying slowest). Choice 0
    tilts the first ``n_tilted`` rows of every member. With ``free_beta``: one empty choice.

    >>> # one member of 6 gratings, one tilted: choice c tilts row c
    """
    if space.free_beta:
        return np.zeros((1, 0), np.int32)
    per, start = [], 0
    for c, t in zip(space.counts, space.n_tilted):
        per.append([tuple(start + r for r in rows)
                    for rows in itertools.combinations(range(c), t)])
        start += c
    combos = [sum(parts, ()) for parts in itertools.product(*per)]
    total = int(sum(space.n_tilted))
    return np.asarray(combos, dtype=np.int32).reshape(len(combos), total)


def _first_tilted(space: LayoutSpace) -> np.ndarray:
    """(n_sites,) bool: choice 0, the first ``n_tilted`` rows of each member (numpy)."""
    mask = np.zeros(space.n_sites, bool)
    start = 0
    for c, t in zip(space.counts, space.n_tilted):
        mask[start:start + t] = True
        start += c
    return mask


def n_choices(space: LayoutSpace) -> int:
    """Number of tilt choices (:func:`tilt_choices`)."""
    return int(tilt_choices(space).shape[0])


def choice_betas(space: LayoutSpace) -> Array:
    """Grating angles of every tilt choice: (n_choices, n_sites), rad."""
    combos = tilt_choices(space)
    mask = np.zeros((combos.shape[0], space.n_sites), bool)
    for c, rows in enumerate(combos):
        mask[c, rows] = True
    return jnp.where(jnp.asarray(mask), space.beta_tilted, space.beta_axial)


def decode(z: ArrayLike, space: LayoutSpace, choice: ArrayLike = 0) -> Sites:
    """Sites of search vector z (jit/vmap/grad): x clipped into each row's member bounds (on a
    member cut at joints, mapped onto its pieces' intervals), the rows of tilt choice ``choice``
    tilted (default 0: the first ``n_tilted`` rows of each member; it may be traced; with
    ``free_beta``: beta = z[2n:], clipped into ``beta_bounds``). Rows member by member, in
    ``space.members`` order."""
    z = jnp.asarray(z)
    chex.assert_shape(z, (space.n_dims,))  # trace-time: a z of another space slices wrongly
    n = space.n_sites
    g = jnp.asarray(space.site_group())
    x = _x_of(z[:n], space, g)
    if space.free_beta:
        beta = jnp.clip(z[2 * n:3 * n], space.beta_bounds[0], space.beta_bounds[1])
    elif isinstance(choice, int) and choice == 0:  # the rule itself: no table of every choice
        beta = jnp.where(jnp.asarray(_first_tilted(space)), space.beta_tilted, space.beta_axial)
    else:
        beta = choice_betas(space).astype(z.dtype)[choice]
    return Sites(x=x, theta=z[n:2 * n], beta=beta.astype(z.dtype),
                 member=jnp.asarray(space.site_member()))


def min_distance(z: ArrayLike, space: LayoutSpace) -> Array:
    """Smallest surface distance between two gratings of one member, mm: sqrt(dx^2 +
    (R dtheta)^2), dtheta wrapped to [-pi, pi]; +inf when no member carries two."""
    z = jnp.asarray(z)
    n = space.n_sites
    g = space.site_group()
    j, k = np.triu_indices(n, 1)
    same = g[j] == g[k]
    if not np.any(same):
        return jnp.asarray(jnp.inf, z.dtype)
    j, k = j[same], k[same]
    x = _x_of(z[:n], space, jnp.asarray(g))
    th = z[n:2 * n]
    dth = jnp.angle(jnp.exp(1j * (th[j] - th[k])))
    r = space.radius[jnp.asarray(g[j])]
    return jnp.min(jnp.sqrt((x[j] - x[k]) ** 2 + (r * dth) ** 2))


def feasible(z: ArrayLike, space: LayoutSpace) -> Array:
    """Bool: the layout respects ``min_spacing`` (always True when it is 0)."""
    if space.min_spacing is None:
        return jnp.asarray(True)
    return (space.min_spacing <= 0) | (min_distance(z, space) >= space.min_spacing)


ValueFn = Callable[[Sites], Array]  # layout -> () criterion value


def as_cost(values: Array, sense: str) -> Array:
    """Criterion values as costs to minimise: negated for "max", non-finite -> +inf."""
    if sense not in ("max", "min"):
        raise ValueError(f"sense must be 'max' or 'min', got {sense!r}")
    cost = -values if sense == "max" else values
    return jnp.where(jnp.isfinite(cost), cost, jnp.inf)


def choice_values(value_fn: ValueFn, z: ArrayLike, space: LayoutSpace) -> Array:
    """Criterion at every tilt choice: (n_choices,), vmapped."""
    return jax.vmap(lambda c: value_fn(decode(z, space, c)))(jnp.arange(n_choices(space)))


def best_choice(value_fn: ValueFn, z: ArrayLike, space: LayoutSpace, sense: str,
                all_choices: bool = True) -> tuple[Array, Array]:
    """Best tilt choice of ``z`` and its criterion value (NaN counts as worst).

    Args:
      value_fn: Sites -> () criterion. z: (n_dims,) search vector. space: the space.
      sense: "max" or "min". all_choices: False: only choice 0 (exact for order-invariant
        criteria).

    Returns:
      (choice index (), value ()); the value is the worst (-inf or +inf) if infeasible.
    """
    vals = (choice_values(value_fn, z, space) if all_choices
            else value_fn(decode(z, space, 0))[None])
    cost = as_cost(vals, sense)
    c = jnp.argmin(cost)
    worst = -jnp.inf if sense == "max" else jnp.inf
    ok = feasible(z, space) & jnp.isfinite(cost[c])
    return c, jnp.where(ok, vals[c], worst)


def make_objective(value_fn: ValueFn, space: LayoutSpace, sense: str,
                   all_choices: bool = True) -> Callable[[Array], Array]:
    """Swarm objective (minimise) of a criterion: best over tilt choices (or choice 0 only),
    +inf where infeasible or non-finite; f(z (n_dims,)) -> ()."""
    as_cost(jnp.zeros(()), sense)  # validate sense

    def objective(z):
        vals = (choice_values(value_fn, z, space) if all_choices
                else value_fn(decode(z, space, 0))[None])
        return jnp.where(feasible(z, space), jnp.min(as_cost(vals, sense)), jnp.inf)

    return objective


def make_fixed_cost(value_fn: ValueFn, space: LayoutSpace, sense: str):
    """(z, choice) -> () cost of the criterion at one tilt choice; +inf where infeasible."""
    as_cost(jnp.zeros(()), sense)

    def cost(z, choice):
        c = as_cost(value_fn(decode(z, space, choice)), sense)
        return jnp.where(feasible(z, space), c, jnp.inf)

    return cost


def make_fixed_pieces(pieces_fn, space: LayoutSpace):
    """(z, choice) -> (k,) pieces of a max-min criterion at one tilt choice (registry
    ``pieces``); -inf everywhere where infeasible (the minimum is then the worst)."""

    def pieces(z, choice):
        p = pieces_fn(decode(z, space, choice))
        return jnp.where(feasible(z, space), p, -jnp.inf)

    return pieces


def slot_bounds(space: LayoutSpace) -> tuple[Array, Array]:
    """Box of y = (z, s) with the tilt choice as one more coordinate s in [0, n_choices)."""
    lower, upper = bounds(space)
    n = n_choices(space)
    return (jnp.append(lower, jnp.zeros((), lower.dtype)),
            jnp.append(upper, jnp.asarray(float(n), upper.dtype)))


def slot_of(y: ArrayLike, space: LayoutSpace) -> Array:
    """Tilt choice floor(s) of y (..., n_dims + 1), clipped to [0, n_choices - 1]; int32."""
    s = jnp.asarray(y)[..., -1]
    return jnp.clip(jnp.floor(s).astype(jnp.int32), 0, n_choices(space) - 1)


def make_slot_objective(value_fn: ValueFn, space: LayoutSpace,
                        sense: str) -> Callable[[Array], Array]:
    """Swarm objective (minimise) over y = (z, s): the criterion at choice floor(s) only (one
    evaluation per particle; a particle changes slot when s crosses an integer)."""
    as_cost(jnp.zeros(()), sense)
    n_dims = space.n_dims

    def objective(y):
        z = y[:n_dims]
        cost = as_cost(value_fn(decode(z, space, slot_of(y, space))), sense)
        return jnp.where(feasible(z, space), cost, jnp.inf)

    return objective


def periodic_mask(space: LayoutSpace) -> np.ndarray:
    """(n_dims,) bool: the angles theta wrap when their box is a whole turn (the paper's)."""
    n = space.n_sites
    turn = abs(float(space.theta_bounds[1] - space.theta_bounds[0]) - 2 * np.pi) < 1e-9
    mask = np.zeros(space.n_dims, bool)
    if turn:
        mask[n:2 * n] = True
    return mask


def encode(sites: Sites, space: LayoutSpace,
           sensors: PointSensors | None = None) -> Array | None:
    """z of a concrete layout in ``space`` (rows reordered: each member's tilted rows first), or
    None when its counts or tilted counts per member are not the space's, or (``free_beta``) an
    angle lies outside ``beta_bounds`` (numpy). The searched point sensors' x are ``sensors``'
    (clipped into their boxes), or without them each box's middle."""
    m, beta = np.asarray(sites.member), np.asarray(sites.beta)
    tilted = (np.zeros(beta.shape, bool) if space.free_beta
              else np.isclose(beta, float(space.beta_tilted)))
    order = []
    for mem, c, t in zip(space.members, space.counts, space.n_tilted):
        rows = np.flatnonzero(m == mem)
        if rows.size != c or int(tilted[rows].sum()) != t:
            return None
        order += list(rows[np.argsort(~tilted[rows], kind="stable")])
    if len(order) != m.size:
        return None
    order = np.asarray(order)
    t = _t_of(np.asarray(sites.x)[order], space, space.site_group())
    parts = [jnp.asarray(t, jnp.asarray(sites.x).dtype), jnp.asarray(sites.theta)[order]]
    if space.free_beta:
        lo, hi = np.asarray(space.beta_bounds)
        eps = 1e-9
        if np.any(beta < lo - eps) or np.any(beta > hi + eps):
            return None
        parts.append(jnp.asarray(sites.beta)[order])
    if space.n_point:
        box = np.asarray(space.sensor_box)
        sx = (box.mean(axis=1) if sensors is None
              else np.clip(np.asarray(sensors.x, float), box[:, 0], box[:, 1]))
        parts.append(jnp.asarray(sx, parts[0].dtype))
    return jnp.concatenate(parts)


def decode_sensors(z: ArrayLike, space: LayoutSpace,
                   strain_sigma: float = STRAIN_SIGMA) -> PointSensors | None:
    """The searched point sensors of search vector z (jit/vmap/grad): each x the last
    coordinates of z (mm along its member), clipped into its ``sensor_box``; strain_sigma the
    gratings' strain noise (one std, strain) the sensors' weights are relative to; None when the
    space searches none."""
    if not space.n_point:
        return None
    z = jnp.asarray(z)
    chex.assert_shape(z, (space.n_dims,))
    x = jnp.clip(z[-space.n_point:], space.sensor_box[:, 0], space.sensor_box[:, 1])
    return PointSensors(x=x, direction=space.sensor_direction.astype(z.dtype),
                        sigma=space.sensor_sigma.astype(z.dtype),
                        kind=jnp.asarray([SENSOR_KINDS.index(k) for k in space.sensor_kinds],
                                         jnp.int32),
                        member=jnp.asarray(space.sensor_members, jnp.int32),
                        strain_sigma=jnp.asarray(strain_sigma, z.dtype))


def space_sensors(space: LayoutSpace) -> PointSensors | None:
    """The searched point sensors at the middle of their boxes (a nominal value: their members,
    kinds, directions and sigmas, what a robust model's plan needs); None without."""
    if not space.n_point:
        return None
    lo, hi = bounds(space)
    return decode_sensors(0.5 * (lo + hi), space)


def sensor_rows(sensors: PointSensors | None, frame: Frame, names=()) -> list[dict]:
    """The ``[[sensors]]`` entries of point sensors (JSON-able; the model file's keys: name,
    kind, member, x mm, direction, sigma): what a layout output file carries."""
    if sensors is None:
        return []
    n = sensors.n_sensors
    names = list(names) if names else [f"sensor{i}" for i in range(n)]
    return [{"name": names[i], "kind": SENSOR_KINDS[int(sensors.kind[i])],
             "member": int(sensors.member[i]), "x": float(sensors.x[i]),
             "direction": [float(v) for v in np.asarray(sensors.direction[i])],
             "sigma": float(sensors.sigma[i])} for i in range(n)]


def layout_rows(sites: Sites, frame: Frame) -> list[list[float]]:
    """Rows [member, x_over_L, theta_deg, beta_deg] of a frame layout (JSON-able)."""
    length = np.asarray(member_axes(frame, np)[0])
    m = np.asarray(sites.member, int)
    x = np.asarray(sites.x) / length[m]
    th, be = np.rad2deg(np.asarray(sites.theta)), np.rad2deg(np.asarray(sites.beta))
    return [[int(a), float(b), float(c), float(d)] for a, b, c, d in zip(m, x, th, be)]


def sites_from_rows(rows, frame: Frame, where: str = "layout") -> Sites:
    """Sites of rows [member, x_over_L, theta_deg, beta_deg] on ``frame``, checked (numpy).

    Raises:
      ValueError: a row that is not four numbers, a member index that does not exist, or a
        grating outside its member (x_over_L outside [0, 1]).
    """
    arr = np.asarray(rows, float) if len(rows) else np.zeros((0, 4))
    if arr.ndim != 2 or arr.shape[1] != 4 or arr.shape[0] < 1:
        raise ValueError(f"{where}: need rows [member, x_over_L, theta_deg, beta_deg], got shape "
                         f"{arr.shape}")
    m = arr[:, 0]
    n = frame.n_members
    bad = np.flatnonzero((m != np.round(m)) | (m < 0) | (m >= n))
    if bad.size:
        raise ValueError(f"{where}: row {int(bad[0])} names member {m[bad[0]]:g}, which does "
                         f"not exist (the frame has members 0 to {n - 1})")
    out = np.flatnonzero((arr[:, 1] < 0) | (arr[:, 1] > 1))
    if out.size:
        i = int(out[0])
        raise ValueError(f"{where}: row {i} puts a grating outside its member {int(m[i])} "
                         f"(x_over_L = {arr[i, 1]:g}; it must lie in [0, 1])")
    length = np.asarray(member_axes(frame, np)[0])
    mi = m.astype(int)
    return make_sites(arr[:, 1] * length[mi], np.deg2rad(arr[:, 2]), np.deg2rad(arr[:, 3]), mi)


def sort_by_member(sites: Sites) -> Sites:
    """The same layout with its rows grouped by member (stable), as a plan expects them."""
    order = np.argsort(np.asarray(sites.member), kind="stable")
    return Sites(x=jnp.asarray(sites.x)[order], theta=jnp.asarray(sites.theta)[order],
                 beta=jnp.asarray(sites.beta)[order], member=jnp.asarray(sites.member)[order])
