"""Layout spaces over a whole inverse frame: gratings on several members, chosen together.

A frame layout is rows (member, x, theta, beta): member an index of the inverse frame, x from
the member's first node (mm), theta and beta in rad. A :class:`FrameSpace` fixes everything
discrete about it: which members carry gratings and how many each (the member assignment), each
member's axial bounds and its tilt rule (the first ``n_tilted`` rows of a member sit at
``beta_tilted``, the others at ``beta_axial``: exact for criteria that do not depend on the row
order within a member, as with :mod:`jifem.placement.layout`). The search vector is z = (x (n,),
theta (n,)) with every grating's x in its own member's box. With ``free_beta`` (as
:func:`jifem.placement.layout.layout_space`'s) every grating's angle is a search variable too,
z = (x (n,), theta (n,), beta (n,)) with beta in ``beta_bounds``, and there is no tilt rule.

The member assignment is discrete and handled exactly: :func:`count_splits` enumerates every
vector of counts per member (each at least its minimum, summing to the total) and
:func:`frame_spaces` gives one space per vector; a search runs each. Every inverse member fits its
section strains from its own gratings, so each needs at least its form's parameter count (6 for
"end", 8 for "distributed"): the default minimum.

:func:`decode` clips every x into its member's bounds, so a decoded layout never leaves its
members, whatever z is.
"""

from __future__ import annotations

import dataclasses
import itertools

import jax
import jax.numpy as jnp
import numpy as np

from jifem._typing import Array, ArrayLike
from jifem.frame import Frame, member_axes
from jifem.section_fits import FORMS
from jifem.sensors import Sites, make_sites


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class FrameSpace:
    """Search space of a frame layout with a fixed count per member.

    Attributes:
      members: inverse member index of each carrying member (static), in row order.
      counts: gratings on each of ``members`` (static).
      n_tilted: tilted gratings on each of ``members`` (static).
      length: (n_carrying,) member lengths L, mm.
      x_segments: (n_carrying, K, 2) the axial intervals each carrying member allows, mm from
        its start: one per piece (the stretch between two joints,
        :func:`jifem.inverse.model_forward.member_pieces`), padded with empty ones.
      x_starts: (n_carrying, K) where each interval starts in the search coordinate: a
        member's intervals laid end to end from its first interval's lower bound (padding:
        +inf). With one piece the coordinate is x itself.
      theta_bounds: (2,) circumferential bounds, rad.
      beta_tilted, beta_axial: the two grating angles, rad (unused with ``free_beta``).
      free_beta: every grating's angle is a search variable in ``beta_bounds`` (static;
        ``n_tilted`` is then all zeros).
      beta_bounds: (2,) bounds of a free angle, rad.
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

    @property
    def n_sites(self) -> int:
        return int(sum(self.counts))

    @property
    def n_dims(self) -> int:
        return (3 if self.free_beta else 2) * self.n_sites

    def site_member(self) -> np.ndarray:
        """(n_sites,) inverse member of every row (numpy)."""
        return np.repeat(np.asarray(self.members, np.int32), self.counts)

    def site_group(self) -> np.ndarray:
        """(n_sites,) index into ``members`` of every row (numpy)."""
        return np.repeat(np.arange(len(self.members)), self.counts)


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


def frame_spaces(frame: Frame, forms, n_gratings: int, *, members=None, min_counts=None,
                 max_counts=None, x_bounds_over_L=(0.2, 0.8),
                 theta_bounds_deg=(-180.0, 180.0), n_tilted=1, beta_tilted_deg: float = 45.0,
                 beta_axial_deg: float = 0.0, free_beta: bool = False,
                 beta_bounds_deg=(0.0, 90.0), pieces=None) -> list[FrameSpace]:
    """One :class:`FrameSpace` per split of ``n_gratings`` over the carrying members.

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
        member one piece; :func:`jifem.inverse.model_forward.model_pieces`). A member cut at
        joints allows the bounds on every piece: a grating keeps off the joints.

    Raises:
      ValueError: an unknown member or form, bounds outside [0, 1] or inverted, a member the
        forms need but that carries nothing, impossible counts, inverted beta bounds.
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
    tilt = ([0] * len(members) if free_beta
            else _per_member(n_tilted, members, "n_tilted", int))
    length = np.asarray(member_axes(frame, np)[0])[members]
    segments, starts = _segments(frame, members, xb, pieces)
    f = jnp.result_type(float)
    spaces = []
    for counts in count_splits(n_gratings, lo_c, hi_c):
        if any(not 0 <= t <= c for t, c in zip(tilt, counts)):
            raise ValueError(f"n_tilted {tilt} must lie in [0, count] per member (counts {counts})")
        spaces.append(FrameSpace(
            members=tuple(members), counts=tuple(counts), n_tilted=tuple(tilt),
            length=jnp.asarray(length, f), x_segments=jnp.asarray(segments, f),
            x_starts=jnp.asarray(starts, f),
            theta_bounds=jnp.deg2rad(jnp.asarray([tlo, thi], f)),
            beta_tilted=jnp.deg2rad(jnp.asarray(beta_tilted_deg, f)),
            beta_axial=jnp.deg2rad(jnp.asarray(beta_axial_deg, f)), free_beta=bool(free_beta),
            beta_bounds=jnp.deg2rad(jnp.asarray([blo, bhi], f))))
    return spaces


def _segments(frame: Frame, members, xb, pieces) -> tuple[np.ndarray, np.ndarray]:
    """(x_segments (n_carrying, K, 2), x_starts (n_carrying, K)) of :class:`FrameSpace`."""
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


def _x_box(space: FrameSpace) -> tuple[Array, Array]:
    """(lower, upper) of each carrying member's search coordinate of x, mm."""
    width = jnp.sum(space.x_segments[..., 1] - space.x_segments[..., 0], axis=-1)
    return space.x_starts[:, 0], space.x_starts[:, 0] + width


def _x_of(t: Array, space: FrameSpace, g: Array) -> Array:
    """x (mm along the member) of search coordinates ``t`` of rows in groups ``g``: clipped
    into the member's box, then mapped interval by interval (slope 1)."""
    lo, hi = _x_box(space)
    t = jnp.clip(t, lo[g], hi[g])
    if space.x_segments.shape[1] == 1:
        return t
    starts = space.x_starts[g]
    k = jnp.sum(t[:, None] >= starts[:, 1:], axis=1)
    rows = jnp.arange(t.shape[0])
    return space.x_segments[g][rows, k, 0] + t - starts[rows, k]


def _t_of(x: np.ndarray, space: FrameSpace, g: np.ndarray) -> np.ndarray:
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


def bounds(space: FrameSpace) -> tuple[Array, Array]:
    """Box of z = (x (n,), theta (n,)[, beta (n,)]): (lower, upper), each (n_dims,); x's search
    coordinate in each row's member (mm: x itself on a member of one piece, else its allowed
    intervals laid end to end), theta and beta in rad."""
    g = jnp.asarray(space.site_group())
    n = space.n_sites
    xlo, xhi = _x_box(space)
    angles = [space.theta_bounds] + ([space.beta_bounds] if space.free_beta else [])
    lower = jnp.concatenate([xlo[g]] + [jnp.full((n,), b[0]) for b in angles])
    upper = jnp.concatenate([xhi[g]] + [jnp.full((n,), b[1]) for b in angles])
    return lower, upper


def _tilted_rows(space: FrameSpace) -> np.ndarray:
    mask = np.zeros(space.n_sites, bool)
    start = 0
    for c, t in zip(space.counts, space.n_tilted):
        mask[start:start + t] = True
        start += c
    return mask


def decode(z: ArrayLike, space: FrameSpace) -> Sites:
    """Sites of search vector z (jit/vmap/grad): x clipped into each row's member bounds (on a
    member cut at joints, mapped onto its pieces' intervals), the first ``n_tilted`` rows of
    each member tilted (with ``free_beta``: beta = z[2n:], clipped into ``beta_bounds``). Rows
    member by member, in ``space.members`` order."""
    z = jnp.asarray(z)
    n = space.n_sites
    g = jnp.asarray(space.site_group())
    x = _x_of(z[:n], space, g)
    if space.free_beta:
        beta = jnp.clip(z[2 * n:3 * n], space.beta_bounds[0], space.beta_bounds[1])
    else:
        beta = jnp.where(jnp.asarray(_tilted_rows(space)), space.beta_tilted, space.beta_axial)
    return Sites(x=x, theta=z[n:2 * n], beta=beta.astype(z.dtype),
                 member=jnp.asarray(space.site_member()))


def encode(sites: Sites, space: FrameSpace) -> Array | None:
    """z of a concrete layout in ``space`` (rows reordered: each member's tilted rows first), or
    None when its counts or tilted counts per member are not the space's, or (``free_beta``) an
    angle lies outside ``beta_bounds`` (numpy)."""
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
    return jnp.concatenate(parts)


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
