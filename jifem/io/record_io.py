"""``jifem sense --smooth`` / ``--filter``: a whole strain record through the smoother or filter
of :mod:`jifem.records`, from a parsed model file.

The displacement columns are the posterior means; with an ``uncertainty`` the ``<column>_std``
columns are the posterior standard deviations: "full" the random part (strain noise, what the
smoother reduces) and the systematic part of the installation (misplacement, gauge) combined,
"noise" the random part alone (:mod:`jifem.records.split`). The noise level is the perturbation
model's (3 sigma = 5 % by default); the process noise is fitted to the record by its marginal
likelihood.
"""

from __future__ import annotations

import numpy as np

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jifem import names
from jifem.forward.member_chain import member_chain
from jifem.forward.recovery import chain_state
from jifem.forward.solve import build_model, solve
from jifem.inverse.patterns import pattern_basis
from jifem.inverse.plan import make_plan
from jifem.io.model_file import MonitorModel
from jifem.io.model_forward import model_forward, model_pieces
from jifem.records.split import record_shape, systematic_scale
from jifem.records.statespace import check_prior, record_model, record_patterns
from jifem.uncertainty import moments as error_model
from jifem.uncertainty.measured import check_uncertainty, strain_jacobian_map
from jifem.uncertainty import perturbation as pert_mod
from jifem.uncertainty import sampling
from jifem.uncertainty.perturbation import Perturbation, paper_perturbation
from jifem.uncertainty.readout import make_pieces, readout, site_lengths

__all__ = ["RECORDS", "SCALE_DRAWS", "check_record", "model_error_setup", "ModelScale",
           "model_scale", "record_columns", "record_status"]

#: Installations of the model file's forward frame drawn per load case for the band's model
#: part (:func:`model_scale`; fixed key 0).
SCALE_DRAWS = 200

#: What ``sense`` does with a record: smooth it (every sample from the whole record) or filter
#: it (every sample from the samples up to it, as on-line).
RECORDS = ("smooth", "filter")


def check_record(record: str) -> str:
    """Return ``record``; ValueError unless it is one of :data:`RECORDS`."""
    if record not in RECORDS:
        raise ValueError(f"unknown record mode {record!r}; choose from {RECORDS}")
    return record


_solve = jax.jit(solve)
_scale = jax.jit(systematic_scale)


@jax.jit
def _installations(draws, setup, quiet):
    """(strains (n_draws, n_sites), errors (n_draws, n_out)) of drawn installations."""
    e = sampling.measured_strains(draws, setup, quiet)
    return e, e @ setup.G.T - setup.reference[None, :]


class ModelScale(NamedTuple):
    """The band's model part of a model file (:func:`model_scale`).

    Attributes:
      kappa: (n_out,) the factor on each output's systematic std (1 where not measured).
      why: what was applied, in words (for stderr and ``--json``).
      draws: installations drawn in all (0: none). points: the point outputs it covers.
    """

    kappa: np.ndarray
    why: str
    draws: int
    points: int


def model_scale(model: MonitorModel, G, perturbation: Perturbation | None = None,
                n_draws: int = SCALE_DRAWS, key=None) -> ModelScale:
    """kappa of the model file's outputs: :func:`jifem.records.systematic_scale` over
    ``n_draws`` installations of its forward frame under each of its ``[[loads]]`` (misplacement
    and gauge as ``perturbation``, no noise; fixed key 0), pooled over the load cases.

    Measured at the ``[[points]]`` (where the forward frame gives the truth: their 6 dofs, mm
    and rad); the nodes' outputs keep 1, as does every output of a model without ``[[loads]]``
    or ``[[points]]``.

    Args:
      model: the parsed model file. G: (n_out, n_sites) its operator (nodes, then 6 rows per
        point). perturbation: default the paper's. n_draws: installations per load case.
      key: PRNG key (default ``jax.random.key(0)``).
    """
    G = np.asarray(G, float)
    ones = np.ones(G.shape[0])
    if not model.loads or not model.points:
        return ModelScale(ones, "kappa 1: the model file has no [[loads]] and [[points]] to draw "
                                "installations from (first-order systematic part)", 0, 0)
    perturbation = paper_perturbation() if perturbation is None else perturbation
    key = jax.random.key(0) if key is None else key
    n, n_pts = len(model.names), len(model.points)
    Gp = G[G.shape[0] - 6 * n_pts:]
    forward, loads = model_forward(model)
    fm = build_model(forward)
    chain, offsets = member_chain(forward, model.frame)
    pieces = make_pieces(model_pieces(model), offsets)
    s_pts = jnp.asarray([offsets[m] + x for m, x in model.points])
    quiet = perturbation._replace(noise_3sigma=0.0)
    draws = pert_mod.draw(key, n_draws, n)
    eps, err = [], []
    for ld in loads:
        sol = _solve(fm, ld)
        st = chain_state(fm, sol, chain, s_pts)
        truth = jnp.concatenate([st.displacement_global, st.rotation_global], axis=-1)
        e, r = _installations(draws, readout(fm, sol, chain, model.sites, pieces, Gp, truth),
                              quiet)
        eps.append(e)
        err.append(r)
    plan, K, widths = model_error_setup(model, perturbation)
    kappa = np.asarray(_scale(Gp, K, jnp.concatenate(eps), jnp.concatenate(err), widths,
                              perturbation))
    out = ones.copy()
    out[G.shape[0] - 6 * n_pts:] = kappa
    k = int(np.argmax(kappa))
    why = (f"kappa from {n_draws} installations x {len(loads)} load cases of the model file's "
           f"forward frame: largest {kappa[k]:.3g} (point {k // 6}, dof {k % 6}), "
           f"{int(np.sum(kappa > 1))} of {kappa.size} point outputs above 1; the nodes keep 1")
    return ModelScale(out, why, n_draws * len(loads), n_pts)


def record_columns(model: MonitorModel, G, strains, record: str = "smooth",
                   uncertainty: str | None = None, perturbation: Perturbation | None = None,
                   prior: str = names.DEFAULT_PRIOR, block: int = 4096,
                   scale=1.0) -> np.ndarray:
    """The output columns of a record: (T, n_out) means, then (T, n_out) stds if
    ``uncertainty``.

    Args:
      model: the parsed model file. G: (n_out, n_sites) its operator (nodes, then points).
      strains: (T, n_sites) the record, mm/mm (NaN: missing reading).
      record: "smooth" or "filter". uncertainty: None, "full" or "noise".
      perturbation: default the paper's. prior: "rw" or "irw". block: samples per block.
      scale: () or (n_out,) factor on the systematic part (:func:`model_scale`'s kappa).

    Raises:
      ValueError: an unknown record mode, prior or uncertainty; a member of form "stations".
    """
    check_record(record)
    check_prior(prior)
    if uncertainty is not None:
        check_uncertainty(uncertainty)
    perturbation = paper_perturbation() if perturbation is None else perturbation
    plan, K, widths = model_error_setup(model, perturbation)
    basis = pattern_basis(plan, model.frame, model.sites, np.asarray(G, float))
    rm = record_model(basis, perturbation.noise_3sigma)
    strains = np.asarray(strains, float)
    shape = record_shape(rm, np.asarray(G), K, strains, widths, perturbation,
                         smooth=record == "smooth", prior=prior, block=block,
                         uncertainty=uncertainty or "full",
                         patterns=record_patterns(basis, strains), scale=scale)
    cols = [np.asarray(shape.mean)]
    if uncertainty is not None:
        cols.append(np.asarray(shape.std))
    return np.concatenate(cols, axis=1)


def record_status(strains, names) -> list[list[str]]:
    """The status column of a record's rows (``missing="reconstruct"``): ``ok``, or ``without
    <names;...>`` for the gratings not read in that sample (the smoother skips them there).

    Args: strains: (n_rows, n_sites) mm/mm, NaN where not read. names: the gratings' names.
    """
    miss = np.isnan(np.asarray(strains, float))
    names = np.asarray(names)
    return [["without " + ";".join(names[m]) if m.any() else "ok"] for m in miss]


def model_error_setup(model: MonitorModel, perturbation: Perturbation):
    """The inputs of the analytic error model of a model file's layout, shared by ``sense``'s
    std columns and the records' split: (plan, K (n_sites, 3, n_sites) the strain Jacobian map,
    widths (n_sites, 3) the misplacement's half-widths, mm along the member and rad)."""
    plan = make_plan(model.frame, model.sites, model.forms, elements=model.elements,
                     points=model.points, solve=model.solve)
    K = strain_jacobian_map(plan, model.frame, model.sites.x, model.sites.theta,
                            model.sites.beta)
    lengths = site_lengths(model.sites, make_pieces(model_pieces(model)))
    return plan, K, error_model.half_widths(perturbation, lengths, plan.n_sites)
