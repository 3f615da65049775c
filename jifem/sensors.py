"""Sensors on a frame: strain gratings (sites, the strain-transfer row, FBG wavelengths) and the
point sensors of the other kinds (a displacement along a direction, a rotation about an axis).

A site is (member, x, theta, beta) (docs/reference.md section 0): x in mm from the member's start node, theta the
circumferential angle from +y towards +z (surface point y = R cos theta, z = R sin theta), beta the
grating's angle from the member axis, turning towards the +theta tangent.

A point sensor (:class:`PointSensors`, docs/sensor-kinds.md) reads one component of the six global
displacements (u, v, w mm; theta_x, theta_y, theta_z rad) at (member, x): ``reading_rows`` gives
its row d (6,), with the unit direction in the translations for a displacement and in the
rotations for a rotation; the kind is data (the row), not a branch.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jifem import names as _names
from jifem._typing import Array, ArrayLike

__all__ = ["PHOTOELASTIC_SILICA", "Sites", "make_sites", "sites_from_degrees", "strain_row",
           "wavelength_to_strain", "strain_to_wavelength", "SENSOR_KINDS", "STRAIN_SIGMA",
           "SENSOR_SIGMA", "PointSensors", "make_point_sensors", "join_sensors", "reading_rows",
           "sensor_weights"]

#: Photo-elastic coefficient of silica fibre (docs/reference.md section 7).
PHOTOELASTIC_SILICA = 0.22


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Sites:
    """Grating sites, one entry per grating, in measurement (row) order.

    Attributes:
      x: axial position from the member's start node, mm; shape (n_sites,).
      theta: circumferential angle, rad; shape (n_sites,).
      beta: grating angle from the member axis, rad; shape (n_sites,).
      member: member index of each grating, int; shape (n_sites,) (0 for a single beam).
    """

    x: Array
    theta: Array
    beta: Array
    member: Array

    @property
    def n_sites(self) -> int:
        return int(np.shape(self.x)[-1])


def make_sites(x: ArrayLike, theta: ArrayLike, beta: ArrayLike,
               member: ArrayLike | None = None) -> Sites:
    """Build :class:`Sites` from arrays (angles in rad).

    Args:
      x: (n_sites,) axial positions, mm.
      theta: (n_sites,) circumferential angles, rad.
      beta: (n_sites,) grating angles, rad.
      member: (n_sites,) member indices; default all 0.

    Raises:
      ValueError: if the arrays differ in length or are empty.
    """
    x, theta, beta = (jnp.asarray(v, dtype=jnp.result_type(float)) for v in (x, theta, beta))
    if x.ndim != 1 or x.shape != theta.shape or x.shape != beta.shape or x.shape[0] == 0:
        raise ValueError(f"x, theta, beta must be equal-length non-empty 1-D arrays, got shapes "
                         f"{x.shape}, {theta.shape}, {beta.shape}")
    member = jnp.zeros(x.shape, jnp.int32) if member is None else jnp.asarray(member, jnp.int32)
    if member.shape != x.shape:
        raise ValueError(f"member has shape {member.shape}, expected {x.shape}")
    return Sites(x=x, theta=theta, beta=beta, member=member)


def sites_from_degrees(rows, length: float, member: ArrayLike | None = None) -> Sites:
    """Sites from (x/L, theta_deg, beta_deg) rows, as printed in the paper's Table 1.

    Args:
      rows: sequence of (x_over_L, theta_deg, beta_deg).
      length: member length L, mm.
      member: optional member index per row.
    """
    rows = np.asarray(rows, dtype=float)
    if rows.ndim != 2 or rows.shape[1] != 3:
        raise ValueError(f"rows must be (n_sites, 3) of (x/L, theta_deg, beta_deg), got {rows.shape}")
    return make_sites(rows[:, 0] * length, np.deg2rad(rows[:, 1]), np.deg2rad(rows[:, 2]), member)


def strain_row(theta: ArrayLike, beta: ArrayLike, radius: ArrayLike, nu: ArrayLike) -> Array:
    """Row T mapping the six section strains to one surface-grating strain (paper eq. 13, corrected).

    eps(theta, beta) = (c^2 - nu s^2)(e1 + R sin(theta) e2 + R cos(theta) e3)
                       + c s (cos(theta) e4 - sin(theta) e5 + R e6),  c = cos beta, s = sin beta.

    The paper prints +sin(theta) on e5; the kinematics (docs/reference.md sections 1-2) give the minus sign.
    The hoop strain of the surface is -nu eps_x (uniaxial stress in the wall).

    Args:
      theta: circumferential grating position, rad; shape (...,).
      beta: grating angle from the member axis, rad; shape (...,).
      radius: outer radius R, mm; scalar or broadcastable to (...,).
      nu: Poisson's ratio; scalar or broadcastable.

    Returns:
      Array of shape (..., 6); ``strain_row(...) @ e`` is the grating strain (mm/mm).

    References:
      Zhao et al. 2018, eq. 13; Gherlone et al. 2012.
    """
    theta, beta = jnp.asarray(theta), jnp.asarray(beta)
    theta, beta = jnp.broadcast_arrays(theta, beta)
    radius = jnp.broadcast_to(jnp.asarray(radius, theta.dtype), theta.shape)
    nu = jnp.broadcast_to(jnp.asarray(nu, theta.dtype), theta.shape)
    c, s = jnp.cos(beta), jnp.sin(beta)
    ct, st = jnp.cos(theta), jnp.sin(theta)
    ax = c * c - nu * s * s
    sh = c * s
    return jnp.stack([ax, ax * radius * st, ax * radius * ct, sh * ct, -sh * st, sh * radius],
                     axis=-1)


def wavelength_to_strain(wavelength: ArrayLike, wavelength0: ArrayLike,
                         reference: ArrayLike | None = None,
                         reference0: ArrayLike | None = None,
                         photoelastic: float = PHOTOELASTIC_SILICA) -> Array:
    """Strain of a fibre Bragg grating from its Bragg wavelength (paper eq. 30, docs/reference.md section 7).

    The Bragg shift obeys dlambda/lambda0 = (1 - p_e) eps + (thermal term). This returns
    eps = (dlambda/lambda0 - dlambda_ref/lambda_ref0) / (1 - p_e): the relative shift of a
    strain-free reference grating on the same fibre, when given, removes the thermal term.
    (Paper eq. 30 writes eps = K dlambda/lambda0 with K = 1 - p_e; dividing by 1 - p_e is the
    standard physical relation, and is what this function does.)

    Args:
      wavelength: measured Bragg wavelengths, nm; shape (..., n_sites).
      wavelength0: unstrained (initial) wavelengths, nm; broadcastable to the above.
      reference: optional wavelengths of a free temperature-reference grating, nm; shape (...,)
        or (..., 1).
      reference0: initial wavelength of the reference grating, nm.
      photoelastic: effective photo-elastic coefficient p_e (0.22 for silica).

    Returns:
      Strain, mm/mm, shape of ``wavelength``.
    """
    lam = jnp.asarray(wavelength)
    rel = (lam - wavelength0) / wavelength0
    if reference is not None:
        if reference0 is None:
            raise ValueError("reference0 (the reference grating's initial wavelength) is required")
        ref = jnp.asarray(reference)
        if ref.ndim == lam.ndim - 1:
            ref = ref[..., None]
        rel = rel - (ref - reference0) / reference0
    return rel / (1.0 - photoelastic)


def strain_to_wavelength(strain: ArrayLike, wavelength0: ArrayLike,
                         photoelastic: float = PHOTOELASTIC_SILICA) -> Array:
    """Inverse of :func:`wavelength_to_strain` without temperature: lambda = lambda0 (1 + (1-p_e) eps),
    ``strain`` in mm/mm, ``wavelength0`` and the result in nm."""
    return jnp.asarray(wavelength0) * (1.0 + (1.0 - photoelastic) * jnp.asarray(strain))


#: Kinds of point sensor, in the order of :attr:`PointSensors.kind` (0 displacement, 1 rotation).
SENSOR_KINDS = _names.SENSOR_KINDS
#: Default standard deviation of one grating strain, mm/mm (1 microstrain, a typical FBG
#: interrogator's resolution): the scale that weighs the strain functional against the readings.
STRAIN_SIGMA = 1.0e-6
#: Default one standard deviation of a point sensor's reading of each kind, when a placement
#: search adds one without a model-file entry to copy (docs/sensor-kinds.md): a displacement
#: sensor (a laser) 3 sigma = 0.05 mm, mm; a rotation sensor (an inclinometer) 3 sigma =
#: 0.0005 rad (0.03 deg), rad.
SENSOR_SIGMA = {"displacement": 0.05 / 3.0, "rotation": 0.0005 / 3.0}


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PointSensors:
    """Displacement and rotation sensors, one entry per sensor, in reading (column) order.

    Attributes:
      x: position from the member's start node, mm; shape (n,).
      direction: (n, 3) unit vector in global axes: the displacement component read, or the axis
        of the rotation read.
      sigma: (n,) one standard deviation of the reading, mm (displacement) or rad (rotation).
      kind: (n,) int, index into :data:`SENSOR_KINDS`.
      member: (n,) int member index (fixed at build time, like a grating's).
      strain_sigma: () standard deviation of one grating strain, mm/mm (:data:`STRAIN_SIGMA`).
    """

    x: Array
    direction: Array
    sigma: Array
    kind: Array
    member: Array
    strain_sigma: Array

    @property
    def n_sensors(self) -> int:
        return int(np.shape(self.x)[-1])


def make_point_sensors(kind, member: ArrayLike, x: ArrayLike, direction: ArrayLike,
                       sigma: ArrayLike, strain_sigma: float = STRAIN_SIGMA) -> PointSensors:
    """Build :class:`PointSensors` (build time: checks and normalises).

    Args:
      kind: a name of :data:`SENSOR_KINDS` or a sequence of them, one per sensor.
      member: (n,) member indices; x: (n,) mm from each member's start node.
      direction: (n, 3) (or (3,) for one sensor) direction in global axes; normalised here.
      sigma: (n,) or scalar standard deviation, mm or rad, > 0.
      strain_sigma: standard deviation of one grating strain, mm/mm, > 0.

    Raises:
      ValueError: on an unknown kind, a zero direction, sigma <= 0 or arrays of different lengths.
    """
    x = np.atleast_1d(np.asarray(x, float))
    n = x.size
    kinds = [kind] * n if isinstance(kind, str) else list(kind)
    bad = [k for k in kinds if k not in SENSOR_KINDS]
    if bad:
        raise ValueError(f"unknown sensor kind {bad[0]!r}; choose from {list(SENSOR_KINDS)}")
    d = np.asarray(direction, float).reshape(-1, 3) if np.size(direction) else np.zeros((0, 3))
    norm = np.linalg.norm(d, axis=1)
    sig = np.broadcast_to(np.asarray(sigma, float), (n,))
    mem = np.broadcast_to(np.asarray(member, int), (n,))
    if len(kinds) != n or d.shape[0] != n:
        raise ValueError(f"point sensors: {n} positions, {len(kinds)} kinds, {d.shape[0]} "
                         "directions; give one of each per sensor")
    if n and not (norm > 0).all():
        raise ValueError(f"point sensor {int(np.argmin(norm))}: the direction is zero")
    if n and not (sig > 0).all():
        raise ValueError(f"point sensor {int(np.argmin(sig))}: sigma must be > 0, got "
                         f"{float(sig.min())}")
    if not strain_sigma > 0:
        raise ValueError(f"strain_sigma must be > 0, got {strain_sigma}")
    f = jnp.result_type(float)
    return PointSensors(x=jnp.asarray(x, f), direction=jnp.asarray(d / np.where(norm > 0, norm, 1)[:, None], f),
                        sigma=jnp.asarray(sig, f),
                        kind=jnp.asarray([SENSOR_KINDS.index(k) for k in kinds], jnp.int32).reshape(n),
                        member=jnp.asarray(mem, jnp.int32), strain_sigma=jnp.asarray(strain_sigma, f))


def join_sensors(*groups: PointSensors | None) -> PointSensors | None:
    """The sensors of several groups, one after another (reading order); None when every group
    is None or empty. The first group's ``strain_sigma`` is kept (pure jnp: the searched
    sensors' x may be traced)."""
    groups = [g for g in groups if g is not None and g.n_sensors]
    if not groups:
        return None
    if len(groups) == 1:
        return groups[0]
    cat = lambda name: jnp.concatenate([jnp.asarray(getattr(g, name)) for g in groups])  # noqa: E731
    return PointSensors(x=cat("x"), direction=cat("direction"), sigma=cat("sigma"),
                        kind=cat("kind"), member=cat("member"),
                        strain_sigma=groups[0].strain_sigma)


def reading_rows(sensors: PointSensors) -> Array:
    """Row d (n, 6) of each sensor: reading = d @ (u, v, w, theta_x, theta_y, theta_z) in global
    axes (the direction in the translations for a displacement, in the rotations for a rotation)."""
    d = jnp.asarray(sensors.direction)
    rot = (jnp.asarray(sensors.kind) == 1)[:, None]
    zero = jnp.zeros_like(d)
    return jnp.concatenate([jnp.where(rot, zero, d), jnp.where(rot, d, zero)], axis=-1)


def sensor_weights(sensors: PointSensors, station_weight: ArrayLike) -> Array:
    """Weight of each reading's squared residual in the inverse functional, (n,).

    lambda = c sigma_eps^2 / sigma^2 with c the station weight (mm) of the sensor's member: a
    reading of std sigma weighs as one station's section strains known to sigma_eps (the strain
    functional sums w_k c_i (e_k - e_k^eps)^2), so the ratio of the weights is the ratio of the
    noises' inverse variances (weighted least squares).

    Args:
      station_weight: (n,) station weight c (mm) of each sensor's member.
    """
    return jnp.asarray(station_weight) * (sensors.strain_sigma / jnp.asarray(sensors.sigma)) ** 2
