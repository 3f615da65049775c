"""Perturbation model of the robustness study (docs/reference.md section 7, paper eq. 29), reusable.

One draw perturbs every grating i independently:

    x_i     -> x_i + dx_over_L L u_x,i          u ~ U[-1, 1]
    theta_i -> theta_i + dtheta u_t,i
    beta_i  -> beta_i + dbeta u_b,i
    eps_i   -> eps_i (1 + (noise_3sigma / 3) z_i) (1 + gauge_sigma g_i) + temperature_sigma tau

with z, g, tau ~ N(0, 1): Gaussian strain noise with 3 sigma = ``noise_3sigma`` of the value, an
optional gauge-factor error per grating and an optional common apparent strain of the fibre
(uncompensated temperature drift, mm/mm; one per draw). The solver is meant to assume the
nominal sites, so only the strains it is fed come from the perturbed ones.

The random numbers are drawn once, standardised (:class:`Draws`: U[-1, 1] and N(0, 1)), and
scaled here: common random numbers, so a criterion built on fixed draws is a deterministic,
differentiable function of the layout and of the perturbation parameters. Draws are vmapped
over explicit keys (``jax.random.split(key, n_draws)``), one key per draw.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jifem import paper
from jifem._typing import Array, ArrayLike
from jifem.sensors import Sites

__all__ = ["Perturbation", "NO_PERTURBATION", "paper_perturbation", "Draws", "draw_one", "draw",
           "offsets", "perturb_sites", "noisy"]


class Perturbation(NamedTuple):
    """Perturbation parameters (a pytree of scalars). Defaults: the paper's eq. 29.

    Attributes:
      dx_over_L: half-width of the uniform axial misplacement, fraction of ``length``.
      dtheta: half-width of the uniform circumferential misplacement, rad (9 deg).
      dbeta: half-width of the uniform grating-angle misplacement, rad (9 deg).
      noise_3sigma: three standard deviations of the Gaussian strain noise, fraction of the
        value (0.05).
      gauge_sigma: standard deviation of the per-grating gauge-factor error, fraction (0: off).
      temperature_sigma: standard deviation of a common apparent strain, mm/mm (0: off).
    """

    dx_over_L: ArrayLike = float(paper.PERTURBATION["dx_over_L"])
    dtheta: ArrayLike = float(np.deg2rad(paper.PERTURBATION["dtheta_deg"]))
    dbeta: ArrayLike = float(np.deg2rad(paper.PERTURBATION["dbeta_deg"]))
    noise_3sigma: ArrayLike = float(paper.PERTURBATION["noise_3sigma"])
    gauge_sigma: ArrayLike = 0.0
    temperature_sigma: ArrayLike = 0.0


#: No perturbation at all: the noise-free, nominal answer.
NO_PERTURBATION = Perturbation(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def paper_perturbation(gauge_sigma: float = 0.0, temperature_sigma: float = 0.0) -> Perturbation:
    """The paper's model (0.05 L, 9 deg, 9 deg, 3 sigma = 5 %), plus the optional extras."""
    return Perturbation(gauge_sigma=float(gauge_sigma), temperature_sigma=float(temperature_sigma))


class Draws(NamedTuple):
    """Standardised random numbers of ``n_draws`` draws of ``n_sites`` gratings.

    Attributes:
      u: (n_draws, n_sites, 3) U[-1, 1]: misplacement of (x, theta, beta).
      z: (n_draws, n_sites) N(0, 1): strain noise.
      g: (n_draws, n_sites) N(0, 1): gauge-factor error.
      tau: (n_draws,) N(0, 1): common apparent strain (temperature drift).
    """

    u: Array
    z: Array
    g: Array
    tau: Array

    @property
    def n_draws(self) -> int:
        return int(self.z.shape[0])


def draw_one(key: Array, n_sites: int, dtype=None) -> Draws:
    """Standardised numbers of one draw (no leading axis); two flat threefry calls."""
    dtype = jnp.result_type(float) if dtype is None else dtype
    k_u, k_n = jax.random.split(key)
    u = jax.random.uniform(k_u, (3 * n_sites,), dtype, -1.0, 1.0).reshape(n_sites, 3)
    n = jax.random.normal(k_n, (2 * n_sites + 1,), dtype)
    return Draws(u=u, z=n[:n_sites], g=n[n_sites:2 * n_sites], tau=n[-1])


def draw(key: Array, n_draws: int, n_sites: int, dtype=None) -> Draws:
    """``n_draws`` standardised draws, one key per draw (vmapped over ``split(key, n_draws)``).

    Args:
      key: PRNG key.
      n_draws: number of draws (e.g. 1000, as the paper).
      n_sites: number of gratings.
      dtype: float dtype (default: the default float, float64 with x64).

    Returns:
      :class:`Draws` with leading axis (n_draws,).

    Raises:
      ValueError: if n_draws or n_sites < 1.
    """
    if n_draws < 1 or n_sites < 1:
        raise ValueError(f"need n_draws >= 1 and n_sites >= 1, got {n_draws}, {n_sites}")
    dtype = jnp.result_type(float) if dtype is None else jnp.dtype(dtype)
    return _draw(key, int(n_draws), int(n_sites), dtype)


@functools.partial(jax.jit, static_argnums=(1, 2, 3))
def _draw(key, n_draws, n_sites, dtype):
    keys = jax.random.split(key, n_draws)
    return jax.vmap(lambda k: draw_one(k, n_sites, dtype))(keys)


def offsets(draws: Draws, params: Perturbation, length: ArrayLike) -> tuple[Array, Array, Array]:
    """(dx mm, dtheta rad, dbeta rad) of the draws, each (n_draws, n_sites).

    Args:
      draws: :class:`Draws`.
      params: :class:`Perturbation`.
      length: length the axial misplacement is a fraction of, mm; scalar or (n_sites,).
    """
    u = draws.u
    dx = u[..., 0] * params.dx_over_L * jnp.asarray(length, u.dtype)
    return dx, u[..., 1] * params.dtheta, u[..., 2] * params.dbeta


def perturb_sites(sites: Sites, draws: Draws, params: Perturbation, length: ArrayLike) -> Sites:
    """Actual (misplaced) sites of every draw.

    Args:
      sites: nominal :class:`~jifem.sensors.Sites`, fields (n_sites,).
      draws: :class:`Draws` (n_draws, n_sites, ...).
      params: :class:`Perturbation`.
      length: length of the member carrying each grating, mm; scalar or (n_sites,).

    Returns:
      :class:`~jifem.sensors.Sites` with fields (n_draws, n_sites) (same members).
    """
    dx, dt, db = offsets(draws, params, length)
    member = jnp.broadcast_to(jnp.asarray(sites.member), dx.shape)
    return Sites(x=jnp.asarray(sites.x) + dx, theta=jnp.asarray(sites.theta) + dt,
                 beta=jnp.asarray(sites.beta) + db, member=member)


def noisy(strains: ArrayLike, draws: Draws, params: Perturbation) -> Array:
    """Measured strains: exact strains with noise, gauge-factor error and drift.

    Args:
      strains: exact strains at the (perturbed) sites, mm/mm; shape (..., n_draws, n_sites)
        (leading axes, e.g. load cases, broadcast).
      draws: :class:`Draws`.
      params: :class:`Perturbation`.

    Returns:
      Measured strains, shape of ``strains``.
    """
    eps = jnp.asarray(strains)
    return (eps * (1.0 + params.noise_3sigma / 3.0 * draws.z) * (1.0 + params.gauge_sigma * draws.g)
            + params.temperature_sigma * draws.tau[:, None])
