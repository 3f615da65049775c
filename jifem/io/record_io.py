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

from jifem import names
from jifem.inverse.patterns import pattern_basis
from jifem.inverse.plan import make_plan
from jifem.io.model_file import MonitorModel
from jifem.io.model_forward import model_pieces
from jifem.records.split import record_shape
from jifem.records.statespace import check_prior, record_model, record_patterns
from jifem.uncertainty import moments as error_model
from jifem.uncertainty.measured import check_uncertainty, strain_jacobian_map
from jifem.uncertainty.perturbation import Perturbation, paper_perturbation
from jifem.uncertainty.readout import make_pieces, site_lengths

__all__ = ["RECORDS", "check_record", "model_error_setup", "record_columns", "record_status"]

#: What ``sense`` does with a record: smooth it (every sample from the whole record) or filter
#: it (every sample from the samples up to it, as on-line).
RECORDS = ("smooth", "filter")


def check_record(record: str) -> str:
    """Return ``record``; ValueError unless it is one of :data:`RECORDS`."""
    if record not in RECORDS:
        raise ValueError(f"unknown record mode {record!r}; choose from {RECORDS}")
    return record


def record_columns(model: MonitorModel, G, strains, record: str = "smooth",
                   uncertainty: str | None = None, perturbation: Perturbation | None = None,
                   prior: str = names.DEFAULT_PRIOR, block: int = 4096) -> np.ndarray:
    """The output columns of a record: (T, n_out) means, then (T, n_out) stds if
    ``uncertainty``.

    Args:
      model: the parsed model file. G: (n_out, n_sites) its operator (nodes, then points).
      strains: (T, n_sites) the record, mm/mm (NaN: missing reading).
      record: "smooth" or "filter". uncertainty: None, "full" or "noise".
      perturbation: default the paper's. prior: "rw" or "irw". block: samples per block.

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
                         patterns=record_patterns(basis, strains))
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
