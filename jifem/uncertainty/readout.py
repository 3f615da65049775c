"""One readout: gratings on a forward chain, read through a fixed operator.

Every Monte-Carlo setup (:class:`~jifem.uncertainty.sampling.MonteCarloSetup`) is built here, by
:func:`readout`, from the same four things: the nominal sites on the inverse members, where each
inverse member starts along the forward chain and where its pieces between joints lie
(:class:`Pieces`, :func:`make_pieces`; the axial misplacement of a grating is a fraction of the
length of the piece it lies on), the rows of the inverse operator that make the outputs, and the
forward values of those outputs. The paper's tube is one member of one piece starting at 0; the
wing's spar three members of one piece each; a model file's frame members cut at its joints.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jifem._typing import Array, ArrayLike
from jifem.forward.recovery import Chain
from jifem.forward.solve import ForwardModel, ForwardSolution
from jifem.sensors import PointSensors, Sites, reading_rows
from jifem.uncertainty.sampling import MonteCarloSetup

__all__ = ["Pieces", "make_pieces", "site_lengths", "chain_positions", "readout"]


class Pieces(NamedTuple):
    """The inverse members on the forward chain and their pieces between joints (a pytree).

    Attributes:
      offset: (n_members,) start of each inverse member along the chain, mm.
      member: (n_pieces,) int32 inverse member of each piece, member by member.
      start: (n_pieces,) start of each piece along its member, mm (0 for a member's first).
      length: (n_pieces,) length of each piece, mm.
      first: (n_members,) int32 index of each member's first piece.
    """

    offset: Array
    member: Array
    start: Array
    length: Array
    first: Array


def make_pieces(boundaries, offsets: ArrayLike | None = None) -> Pieces:
    """:class:`Pieces` from each member's piece boundaries (build time, numpy).

    Args:
      boundaries: per inverse member, the increasing boundaries of its pieces along it,
        (0, joints..., L) mm (:func:`jifem.io.model_forward.member_pieces`; a member without
        joints: (0, L)).
      offsets: (n_members,) start of each member along the forward chain, mm (default 0: where
        the sites are not read on a chain, only their lengths are used).

    Returns:
      :class:`Pieces` (arrays of the default float dtype).
    """
    f = jnp.result_type(float)
    member, start, length, first = [], [], [], []
    for m, p in enumerate(boundaries):
        p = np.asarray(p, float)
        first.append(len(start))
        member += [m] * (p.size - 1)
        start += list(p[:-1])
        length += list(np.diff(p))
    n = len(first)
    offsets = np.zeros(n) if offsets is None else np.asarray(offsets, float)
    return Pieces(offset=jnp.asarray(offsets, f), member=jnp.asarray(member, jnp.int32),
                  start=jnp.asarray(start, f), length=jnp.asarray(length, f),
                  first=jnp.asarray(first, jnp.int32))


def site_lengths(sites: Sites, pieces: Pieces) -> Array:
    """(n_sites,) length of the piece each grating lies on, mm: what its axial misplacement is
    a fraction of (pure jnp; no gradient in the sites).

    A grating at x on member m lies on m's last piece that starts at or before x (its first
    piece for x < 0, its last for x beyond the member's end).
    """
    member = jnp.asarray(sites.member)
    x = jnp.asarray(sites.x)
    on = ((pieces.member[None, :] == member[:, None])
          & (pieces.start[None, :] <= x[:, None]))  # (n_sites, n_pieces)
    k = pieces.first[member] + jnp.maximum(jnp.sum(on, axis=-1) - 1, 0)
    return pieces.length[k]


def chain_positions(sites: Sites, pieces: Pieces) -> Array:
    """(n_sites,) position of each grating along the forward chain, mm: its member's offset
    plus its x (differentiable in x)."""
    return pieces.offset[jnp.asarray(sites.member)] + jnp.asarray(sites.x)


def readout(model: ForwardModel, solution: ForwardSolution, chain: Chain, sites: Sites,
            pieces: Pieces, G: ArrayLike, reference: ArrayLike,
            sensors: PointSensors | None = None) -> MonteCarloSetup:
    """The :class:`~jifem.uncertainty.sampling.MonteCarloSetup` of a layout under one load.

    Args:
      model, solution: the forward model and its solution for the load case.
      chain: the straight chain of forward members under the inverse members.
      sites: nominal layout on the inverse members (x mm from each member's start, rad); its
        fields may be traced (differentiable in x, theta, beta).
      pieces: the members on the chain and their pieces (:func:`make_pieces`).
      G: (n_out, n_sites) the fixed inverse operator's rows of the outputs, in ``sites``' order.
      reference: the forward values of the outputs, any shape of n_out entries (flattened).
      sensors: optional point sensors (displacement, rotation) on the inverse members, read on
        the same chain; G then carries their columns after the gratings'.

    Returns:
      :class:`~jifem.uncertainty.sampling.MonteCarloSetup` (arrays of the default float dtype).
    """
    f = jnp.result_type(float)
    extra = {}
    if sensors is not None and sensors.n_sensors:
        extra = dict(sensor_s=jnp.asarray(pieces.offset[jnp.asarray(sensors.member)]
                                          + jnp.asarray(sensors.x), f),
                     sensor_rows=jnp.asarray(reading_rows(sensors), f),
                     sensor_sigma=jnp.asarray(sensors.sigma, f))
    return MonteCarloSetup(model=model, solution=solution, chain=chain,
                           s=jnp.asarray(chain_positions(sites, pieces), f),
                           theta=jnp.asarray(sites.theta, f), beta=jnp.asarray(sites.beta, f),
                           length=site_lengths(sites, pieces), G=jnp.asarray(G, f),
                           reference=jnp.asarray(reference, f).reshape(-1), **extra)
