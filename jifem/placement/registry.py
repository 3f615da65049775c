"""Registry of placement criteria (docs/reference.md section 4): ``CRITERIA[name] -> Criterion``.

Names: ``gap`` (the paper's eq. 24, in its convention: mm, rows in sensor order), ``cond``,
``sigma_min``, ``logdet`` (on the column-scaled A: order- and unit-free), ``robust`` (the
95th percentile of the tip error under the perturbation model of docs/reference.md section 7,
worst over the paper's loads A-C; see :mod:`jifem.placement.robust_criterion`) and the per-entry
``robust_relative`` and ``robust_ratio`` (worst over loads and tip dofs, relative to the
reference or to a baseline layout; :mod:`jifem.placement.entry_criterion`).

Each entry gives the true value ``value(sites, problem)``, the smoothed ``smooth(sites,
problem)`` used by gradient refinement (same sense), the ``sense`` ("max" or "min") and whether
it depends on the row order. Every function is a pure function of a layout (jit, vmap, grad).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp

from jifem import conditioning, eig
from jifem import paper
from jifem._typing import Array
from jifem.config import warn_if_x32
from jifem.materials import Material
from jifem.placement import entry_criterion
from jifem.placement import robust_criterion
from jifem.section_fits import FORMS, check_form, sensor_matrix, shear_ratios
from jifem.sections import CrossSection
from jifem.sensors import Sites


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Problem:
    """What a criterion needs besides the layout.

    Attributes:
      form: section-strain form, "end" (6 parameters) or "distributed" (8) (static).
      eig_method: eigenvalue back end of the gap, "lapack" or "kernel" (static).
      radius: outer radius R, mm. nu: Poisson's ratio. m_y, m_z: shear ratios, mm^2.
      length: member length L, mm.
      robust: the robust criterion's model (:class:`jifem.placement.robust_criterion.RobustModel`,
        from :func:`jifem.placement.robust_model`), or None when the robust criterion is not used.
      entry: the per-entry criteria's model (:class:`jifem.placement.entry_criterion.EntryModel`),
        or None.
    """

    form: str = dataclasses.field(metadata=dict(static=True))
    eig_method: str = dataclasses.field(metadata=dict(static=True))
    radius: Array
    nu: Array
    m_y: Array
    m_z: Array
    length: Array
    robust: Any = None
    entry: Any = None


def make_problem(form: str, *, section: CrossSection | None = None,
                 material: Material | None = None, length: float = paper.LENGTH,
                 eig_method: str | None = None, robust: Any = None,
                 entry: Any = None) -> Problem:
    """A :class:`Problem` for one member (default: the paper's cantilever tube).

    Raises:
      ValueError: on an unknown form or eigenvalue method.
    """
    warn_if_x32("jifem.placement.make_problem")
    check_form(form)
    eig_method = conditioning.default_eig_method() if eig_method is None else eig_method
    if eig_method not in conditioning.EIG_METHODS:
        raise ValueError(f"unknown eigenvalue method {eig_method!r}; choose from {conditioning.EIG_METHODS}")
    section = paper.section() if section is None else section
    material = paper.material() if material is None else material
    m_y, m_z = shear_ratios(section, material)
    f = jnp.result_type(float)
    return Problem(form=form, eig_method=eig_method, radius=jnp.asarray(section.R, f),
                   nu=jnp.asarray(material.nu, f), m_y=jnp.asarray(m_y, f),
                   m_z=jnp.asarray(m_z, f), length=jnp.asarray(length, f), robust=robust,
                   entry=entry)


def matrix(sites: Sites, problem: Problem) -> Array:
    """Sensor-to-parameter map A of a layout, paper convention (mm); (m, n_params)."""
    return sensor_matrix(sites.x, sites.theta, sites.beta, problem.form, radius=problem.radius,
                         nu=problem.nu, m_y=problem.m_y, m_z=problem.m_z)


class Criterion(NamedTuple):
    """One placement criterion.

    Attributes:
      value: (sites, problem) -> () true value (NaN where it cannot be trusted).
      smooth: (sites, problem) -> () smoothed variant for gradients, same sense.
      sense: "max" or "min".
      order_invariant: the value does not change when rows are permuted.
      unit: unit of the value, for tables.
      description: one line.
      needs_square: defined only for a square A (as many gratings as the form has parameters).
      pieces: (sites, problem) -> (k,) for a max-min criterion, the pieces whose minimum is the
        value (the gap: every pairwise eigenvalue distance), for the epigraph polish
        (:mod:`jifem.optim.maxmin`); None for the others.
    """

    value: Callable[[Sites, Problem], Array]
    smooth: Callable[[Sites, Problem], Array]
    sense: str
    order_invariant: bool
    unit: str
    description: str
    needs_square: bool = False
    pieces: Callable[[Sites, Problem], Array] | None = None


def _gap(s, p):
    return conditioning.eig_gap(matrix(s, p), p.eig_method)


def _gap_pieces(s, p):
    w, ok = conditioning.eigenvalues(matrix(s, p), p.eig_method)
    return jnp.where(ok, jnp.sqrt(eig.pair_sq_distances(w)), jnp.nan)


def _soft_gap(s, p):
    return conditioning.soft_gap(matrix(s, p), method=p.eig_method)


def _cond(s, p):
    return conditioning.cond(matrix(s, p))


def _soft_log_cond(s, p):
    return conditioning.soft_log_cond(matrix(s, p))


def _sigma_min(s, p):
    return conditioning.sigma_min(matrix(s, p))


def _soft_sigma_min(s, p):
    return conditioning.soft_sigma_min(matrix(s, p))


def _logdet(s, p):
    return conditioning.logdet(matrix(s, p))


def _entry(against, smooth):
    f = entry_criterion.soft_worst_ratio if smooth else entry_criterion.worst_ratio

    def fn(s, p):
        return f(s, entry_criterion.model_of(p, against), against)

    return fn


CRITERIA: dict[str, Criterion] = {
    "gap": Criterion(_gap, _soft_gap, "max", False, "mm^-1 scale (paper units)",
                     "min |lambda_j - lambda_k| of A (paper eq. 24, mm, sensor order)",
                     needs_square=True, pieces=_gap_pieces),
    "cond": Criterion(_cond, _soft_log_cond, "min", True, "-",
                      "2-norm condition number of the column-scaled A"),
    "sigma_min": Criterion(_sigma_min, _soft_sigma_min, "max", True, "-",
                           "smallest singular value of the column-scaled A"),
    "logdet": Criterion(_logdet, _logdet, "max", True, "-",
                        "log det((AD)^T AD), D-optimal"),
    # Exactly row-order invariant: draws follow the gratings' x order (jifem.placement.robust_criterion).
    "robust": Criterion(robust_criterion.robust_value, robust_criterion.robust_smooth, "min", True,
                        "mm",
                        "95th percentile of the tip error |(dv, dw)| under misplacement and "
                        "noise, worst over loads A-C"),
    # Per entry (load case x tip dof), jifem.placement.entry_criterion; draws in x order as above.
    "robust_relative": Criterion(_entry("reference", False), _entry("reference", True), "min",
                                 True, "-", "worst over loads and tip dofs of the error "
                                 "statistic (p95) / |reference displacement|"),
    "robust_ratio": Criterion(_entry("baseline", False), _entry("baseline", True), "min", True,
                              "-", "worst over loads and tip dofs of the error statistic (p95) "
                              "/ the baseline layout's"),
}

def get(name: str) -> Criterion:
    """Registry entry by name.

    Raises:
      ValueError: on an unknown name.
    """
    if name not in CRITERIA:
        raise ValueError(f"unknown criterion {name!r}; choose from {sorted(CRITERIA)}")
    return CRITERIA[name]


def check_sensor_count(form: str, n_sensors: int | None, criterion: str) -> int:
    """The number of gratings of a search with ``criterion`` in ``form`` (build time).

    Args:
      form: "end" (6 parameters) or "distributed" (8).
      n_sensors: number of gratings m, or None for the form's parameter count.
      criterion: registry name.

    Returns:
      m: at least the form's parameter count (the fit needs it), and exactly it for a criterion
      that needs a square A (the gap).

    Raises:
      ValueError: on an unknown form or criterion, or a count the criterion cannot use.
    """
    check_form(form)
    entry = get(criterion)
    n_params = FORMS[form]
    m = n_params if n_sensors is None else int(n_sensors)
    if m < n_params:
        raise ValueError(f"the {form} form has {n_params} parameters: need at least {n_params} "
                         f"gratings, got {m}")
    if entry.needs_square and m != n_params:
        raise ValueError(f"the {criterion} needs a square sensor map: {n_params} gratings for the "
                         f"{form} form, got {m}")
    return m


def _applies(name: str, sites: Sites, problem: Problem) -> bool:
    """Whether criterion ``name`` is defined at this layout and problem (outside jit): a square
    A where it needs one, a robust model for the robust criterion, an entry model (with a
    baseline for robust_ratio) for the per-entry ones."""
    if name == "robust" and problem.robust is None:
        return False
    if name in ("robust_relative", "robust_ratio") and (problem.entry is None or (
            name == "robust_ratio" and problem.entry.baseline is None)):
        return False
    return not (get(name).needs_square and int(sites.x.shape[0]) != FORMS[problem.form])


def evaluate_all(sites: Sites, problem: Problem, names=None) -> dict[str, float]:
    """Every registry criterion at one layout (outside jit), as floats.

    A criterion that does not apply (the gap of a non-square A, the robust
    criterion when ``problem.robust`` is None) is skipped (absent from the dict).
    """
    names = list(CRITERIA) if names is None else list(names)
    out = {}
    for name in names:
        if not _applies(name, sites, problem):
            continue
        out[name] = float(jax.jit(get(name).value)(sites, problem))
    return out
