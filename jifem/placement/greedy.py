"""Greedy D-optimal layouts on a candidate grid: a cheap first layout and a seed of the swarms
(``jifem place --init greedy``, ``init="greedy"`` of the searches).

The candidates are the rows of a grid of the layout space (per carrying member: axial stations
over its allowed intervals, circumferential angles, and the grating angles the space allows: the
tilted and axial angles under the rule, a grid of ``beta_bounds`` with ``free_beta``). Each
candidate's row of the whitened map W = A S^-1 / sigma (:func:`jifem.placement.registry.whitened`:
the readings in units of their noise std, the parameters in microstrain of the strain they cause)
is its contribution w w^T to the Fisher information F of the section fits' parameters (members'
parameters side by side: F is block-diagonal). Step by step the candidate that most raises
log det(F + ridge I) is added (the matrix determinant lemma: the gain is log(1 + w^T F^-1 w)),
under the space's counts per member and tilted gratings per member. This is the classical greedy
D-optimal design (Fisher information with the noise model); its order is PySensors' QR pivoting's
while fewer rows than parameters are chosen, up to the ridge.

Everything here runs once per search, in numpy, outside jit.
"""

from __future__ import annotations

import numpy as np

from jifem.placement import registry
from jifem.placement import space as sp
from jifem.sensors import Sites, make_sites

__all__ = ["INITS", "candidate_rows", "greedy_d_optimal", "seed_vector"]

#: Swarm initialisations: uniform particles, or one particle of every swarm at the greedy pick.
INITS = ("random", "greedy")
#: Ridge of the greedy's Fisher information (1/ue^2): the first picks see every direction.
RIDGE = 1e-6


def candidate_rows(space: sp.LayoutSpace, n_x: int = 25, n_theta: int = 24,
                   beta_step_deg: float = 15.0) -> tuple[Sites, np.ndarray, np.ndarray]:
    """The candidate grid of ``space``: (sites (n,), group (n,) index into ``space.members``,
    tilted (n,) bool: at the space's tilted angle).

    Args:
      space: :class:`~jifem.placement.space.LayoutSpace`.
      n_x: axial stations per allowed interval of each member.
      n_theta: circumferential angles over the space's theta bounds.
      beta_step_deg: with ``free_beta``, the step of the grating angles over the bounds, deg.
    """
    seg = np.asarray(space.x_segments)
    th_lo, th_hi = (float(v) for v in np.asarray(space.theta_bounds))
    full = np.isclose(th_hi - th_lo, 2 * np.pi)
    theta = np.linspace(th_lo, th_hi, n_theta, endpoint=not full)
    if space.free_beta:
        lo, hi = (float(v) for v in np.asarray(space.beta_bounds))
        betas = np.linspace(lo, hi, max(2, int(round(np.degrees(hi - lo) / beta_step_deg)) + 1))
    else:
        betas = np.asarray([float(space.beta_axial), float(space.beta_tilted)])
    rows = []
    for g, member in enumerate(space.members):
        ok = np.isfinite(np.asarray(space.x_starts)[g]) & (seg[g, :, 1] > seg[g, :, 0])
        xs = np.concatenate([np.linspace(a, b, n_x) for a, b in seg[g, ok]])
        X, T, B = (a.ravel() for a in np.meshgrid(xs, theta, betas, indexing="ij"))
        rows.append((X, T, B, np.full(X.shape, member), np.full(X.shape, g)))
    X, T, B, M, G = (np.concatenate(c) for c in zip(*rows))
    tilted = (np.zeros(X.shape, bool) if space.free_beta
              else np.isclose(B, float(space.beta_tilted)))
    return make_sites(X, T, B, M), G, tilted


def greedy_d_optimal(problem: registry.Problem, space: sp.LayoutSpace, **grid) -> Sites:
    """The greedy D-optimal layout of ``space`` on its candidate grid (module docstring): rows
    grouped by member in ``space.members`` order, each member's by x (mm, rad).

    Args:
      problem: :class:`~jifem.placement.registry.Problem` (the members' sections and
        ``strain_sigma``).
      space: :class:`~jifem.placement.space.LayoutSpace` (counts and tilted counts per member).
      grid: keywords of :func:`candidate_rows`.
    """
    cands, group, tilted = candidate_rows(space, **grid)
    Ws = registry.whitened(registry.matrices(cands, problem), problem)
    W = np.concatenate([np.asarray(w) for w in Ws], axis=1)  # (n, all parameters)
    quota = {}  # (group, tilted) -> gratings still to place
    for g, (c, t) in enumerate(zip(space.counts, space.n_tilted)):
        quota[(g, True)], quota[(g, False)] = (0, c) if space.free_beta else (t, c - t)
    F = RIDGE * np.eye(W.shape[1])
    chosen = []
    for _ in range(space.n_sites):
        Finv = np.linalg.inv(F)
        gain = np.log1p(np.einsum("ij,jk,ik->i", W, Finv, W))
        gain[chosen] = -np.inf
        for (g, t), left in quota.items():
            if left <= 0:
                gain[(group == g) & (tilted == t)] = -np.inf
        i = int(np.argmax(gain))
        chosen.append(i)
        quota[(int(group[i]), bool(tilted[i]))] -= 1
        F = F + np.outer(W[i], W[i])
    sel = np.asarray(chosen)
    sel = sel[np.lexsort((np.asarray(cands.x)[sel], group[sel]))]
    return make_sites(*(np.asarray(v)[sel] for v in (cands.x, cands.theta, cands.beta,
                                                      cands.member)))


def seed_vector(problem: registry.Problem, space: sp.LayoutSpace) -> np.ndarray:
    """(n_dims,) the search vector z of :func:`greedy_d_optimal`'s layout in ``space``
    (:func:`~jifem.placement.space.encode`)."""
    z = sp.encode(greedy_d_optimal(problem, space), space)
    if z is None:  # the pick follows the space's counts: encode accepts it
        raise ValueError("the greedy layout does not fit the layout space")
    return np.asarray(z)
