"""Monte-Carlo chain shared by the robustness and wing studies and the robust placement
criterion (paper eq. 29; docs/studies.md).

One draw: every grating is misplaced (the forward solver's exact fields are read at the actual
sites, with the thin-wall shear flow), the strains get measurement errors, and the FIXED inverse
operator built at the nominal layout maps them to the outputs (the solver assumes the nominal
sites, as in the paper). :func:`outputs` is that chain for given standardised draws (pure,
vmappable over load cases, differentiable in the layout and the operator);
:func:`draw_outputs` draws them from a key (``jax.random.split(key, n_draws)``) under one jit,
split over the processes when there are several (:mod:`jifem.distributed`).

The perturbation model (standardised draws, how they act on sites and strains) is
:mod:`jifem.uncertainty.perturbation`'s; this module only wires it to a forward solution and an
operator; :mod:`jifem.uncertainty.readout` builds the setup.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jifem import distributed
from jifem._typing import Array
from jifem.forward.recovery import Chain, chain_state, site_strains_on_chain
from jifem.forward.solve import ForwardModel, ForwardSolution
from jifem.sensors import Sites
from jifem.uncertainty import perturbation as pert

__all__ = ["MonteCarloSetup", "nominal_strains", "sensor_readings", "sensor_noise",
           "measured_strains", "outputs", "draw_outputs", "draw_keys", "gather_draws",
           "keyed_outputs", "nominal_outputs"]


class MonteCarloSetup(NamedTuple):
    """Everything one draw needs, as arrays (a pytree: pass it to jitted functions); build it
    with :func:`jifem.uncertainty.readout.readout`.

    Attributes:
      model: the forward reference model (:class:`~jifem.forward.solve.ForwardModel`).
      solution: its solution for one load case.
      chain: the straight chain of forward members that carries the gratings.
      s: (n_sites,) nominal grating positions along the chain, mm.
      theta: (n_sites,) nominal circumferential angles, rad.
      beta: (n_sites,) nominal grating angles, rad.
      length: (n_sites,) length that the axial misplacement is a fraction of (the member or
        section that carries each grating), mm.
      G: (n_out, n_sites + n_sensors) the fixed inverse operator at the nominal layout
        (outputs = G readings: the strains, then the point sensors').
      reference: (n_out,) the forward model's values of the outputs.
      sensor_s: (n_sensors,) positions of the point sensors (displacement, rotation) along the
        chain, mm; sensor_rows: (n_sensors, 6) their rows
        (:func:`jifem.sensors.reading_rows`); sensor_sigma: (n_sensors,) their noise, mm or rad.
        Empty without point sensors.
    """

    model: ForwardModel
    solution: ForwardSolution
    chain: Chain
    s: Array
    theta: Array
    beta: Array
    length: Array
    G: Array
    reference: Array
    sensor_s: Array = np.zeros(0)
    sensor_rows: Array = np.zeros((0, 6))
    sensor_sigma: Array = np.zeros(0)


def nominal_strains(setup: MonteCarloSetup) -> Array:
    """Exact grating strains at the nominal sites; (n_sites,), mm/mm."""
    return site_strains_on_chain(setup.model, setup.solution, setup.chain, setup.s, setup.theta,
                                 setup.beta)


def sensor_readings(setup: MonteCarloSetup) -> Array:
    """Exact readings of the point sensors at their nominal positions; (n_sensors,), mm or rad
    (the forward fields in global axes along each sensor's row)."""
    if setup.sensor_sigma.shape[0] == 0:
        return jnp.zeros(0, setup.s.dtype)
    st = chain_state(setup.model, setup.solution, setup.chain, setup.sensor_s)
    u = jnp.concatenate([st.displacement_global, st.rotation_global], axis=-1)  # (n, 6)
    return jnp.einsum("pd,pd->p", jnp.asarray(setup.sensor_rows, u.dtype), u)


def sensor_noise(keys: Array, n_sensors: int, dtype=None) -> Array:
    """(n_keys, n_sensors) N(0, 1) noise of the point sensors, one row per draw key, from a key
    folded off the draw's (the gratings' draws are unchanged by the sensors)."""
    dtype = jnp.result_type(float) if dtype is None else dtype
    return jax.vmap(lambda k: jax.random.normal(jax.random.fold_in(k, 1), (n_sensors,),
                                                dtype))(keys)


def _nominal_sites(setup: MonteCarloSetup) -> Sites:
    return Sites(x=setup.s, theta=setup.theta, beta=setup.beta,
                 member=jnp.zeros(setup.s.shape, jnp.int32))


def measured_strains(draws: pert.Draws, setup: MonteCarloSetup,
                     perturbation: pert.Perturbation) -> Array:
    """Strains the perturbed measurements give (:mod:`jifem.uncertainty.perturbation`'s model).

    Args:
      draws: standardised draws (:func:`jifem.uncertainty.perturbation.draw`), leading axis
        (n_draws,).
      setup: :class:`MonteCarloSetup`.
      perturbation: :class:`jifem.uncertainty.perturbation.Perturbation`.

    Returns:
      (n_draws, n_sites) measured strains, mm/mm: exact (forward fields, thin-wall shear flow)
      at the misplaced sites, then with noise, gauge-factor error and drift.
    """
    actual = pert.perturb_sites(_nominal_sites(setup), draws, perturbation, setup.length)
    eps = site_strains_on_chain(setup.model, setup.solution, setup.chain, actual.x, actual.theta,
                                actual.beta)  # (n_draws, n_sites)
    return pert.noisy(eps, draws, perturbation)


def outputs(draws: pert.Draws, setup: MonteCarloSetup, perturbation: pert.Perturbation,
            sensor_z: Array | None = None) -> Array:
    """Outputs G eps of the perturbed measurements of given draws (pure; no jit of its own).

    Args:
      draws: standardised draws, leading axis (n_draws,), columns in ``setup``'s site order.
      setup: :class:`MonteCarloSetup` (its sites may be traced: differentiable in them).
      perturbation: :class:`jifem.uncertainty.perturbation.Perturbation`.
      sensor_z: (n_draws, n_sensors) N(0, 1) noise of the point sensors (:func:`sensor_noise`);
        needed when the setup has some: their readings are the exact ones plus sigma z.

    Returns:
      (n_draws, n_out) outputs of each draw (mm, rad); subtract ``setup.reference`` for errors.
    """
    eps = measured_strains(draws, setup, perturbation)  # (n_draws, n_sites)
    n = eps.shape[-1]
    out = jnp.einsum("os,ds->do", setup.G[:, :n], eps)
    if setup.sensor_sigma.shape[0]:
        r = sensor_readings(setup) + jnp.asarray(sensor_z) * setup.sensor_sigma
        out = out + jnp.einsum("op,dp->do", setup.G[:, n:], r)
    return out


def draw_outputs(key: Array, setup: MonteCarloSetup, perturbation: pert.Perturbation,
                 n_draws: int) -> Array:
    """Outputs of ``n_draws`` perturbed measurements through the fixed operator.

    Draw i uses key i of ``jax.random.split(key, n_draws)`` (as
    :func:`jifem.uncertainty.perturbation.draw`). With several processes
    (:mod:`jifem.distributed`) each evaluates its own block of the draws and the outputs are
    gathered; alone, or traced, it is one jitted vmap over all the draws.

    Args:
      key: PRNG key.
      setup: :class:`MonteCarloSetup`.
      perturbation: :class:`jifem.uncertainty.perturbation.Perturbation` (a pytree of scalars).
      n_draws: number of draws (a Python int).

    Returns:
      (n_draws, n_out) outputs G eps of each draw (mm, rad).

    Raises:
      ValueError: if n_draws < 1.
    """
    keys = draw_keys(key, n_draws)
    return gather_draws(keyed_outputs(keys, setup, perturbation), n_draws)


def draw_keys(key: Array, n_draws: int) -> Array:
    """This process's block of the draw keys ``jax.random.split(key, n_draws)`` (all of them
    when alone; :func:`jifem.distributed.take_block`)."""
    if int(n_draws) < 1:
        raise ValueError(f"need n_draws >= 1, got {n_draws}")
    return distributed.take_block(jax.random.split(key, int(n_draws)))


def gather_draws(values: Array, n_draws: int) -> Array:
    """Every process's block of draw outputs, in draw order: (n_draws, n_out) on every process
    (:func:`jifem.distributed.gather_blocks`; the identity when alone)."""
    return distributed.gather_blocks(values, int(n_draws), "the Monte-Carlo draws")


@jax.jit
def keyed_outputs(keys: Array, setup: MonteCarloSetup, perturbation: pert.Perturbation) -> Array:
    """Outputs of the draws of given keys (one jit, vmapped over the keys, no collective).

    Args:
      keys: (n,) PRNG keys, one per draw (:func:`draw_keys`).
      setup: :class:`MonteCarloSetup`.
      perturbation: :class:`jifem.uncertainty.perturbation.Perturbation`.

    Returns:
      (n, n_out) outputs G eps (mm, rad).
    """
    n_sites, dtype = setup.s.shape[0], setup.s.dtype
    draws = jax.vmap(lambda k: pert.draw_one(k, n_sites, dtype))(keys)
    z = sensor_noise(keys, setup.sensor_sigma.shape[0], dtype)
    return outputs(draws, setup, perturbation, z)


def nominal_outputs(setup: MonteCarloSetup) -> Array:
    """Noise-free outputs G eps(nominal sites) (with the sensors' exact readings); (n_out,)."""
    return setup.G @ jnp.concatenate([nominal_strains(setup), sensor_readings(setup)])
