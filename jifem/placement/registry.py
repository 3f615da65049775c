"""Registry of placement criteria (docs/reference.md section 4): ``CRITERIA[name] -> Criterion``.

Names: ``gap`` (the paper's eq. 24, in its convention: mm, rows in sensor order; one member with a
square A), ``cond``, ``sigma_min``, ``logdet`` (on the column-scaled A of each member: order- and
unit-free; over a frame the worst member's cond and sigma_min, the sum of the logdets), and the
robust criteria of :mod:`jifem.placement.criteria` on the problem's robust model: ``robust`` (mm,
the worst load case of the p95 of the output error's norm; a tube's tip |(dv, dw)|),
``robust_relative`` (the worst, over load cases and dofs, of the error statistic over the RMS of
the forward value) and ``robust_ratio`` (the worst ratio to a baseline layout's).

Each entry gives the true value ``value(sites, problem)``, the smoothed ``smooth(sites,
problem)`` used by gradient refinement (same sense), the ``sense`` ("max" or "min") and whether
it depends on the row order. Every function is a pure function of a layout (jit, vmap, grad).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jifem import conditioning, eig
from jifem._typing import Array
from jifem.config import warn_if_x32
from jifem.frame import member_axes, member_properties
from jifem.placement import criteria as rc
from jifem.placement.problem import PlacementProblem, tube_frame
from jifem.section_fits import FORMS, check_form, sensor_matrix, shear_ratios
from jifem.sensors import Sites

__all__ = ["CRITERIA", "Criterion", "Problem", "make_problem", "problem_of", "matrix",
           "matrices", "get", "check_sensor_count", "evaluate_all"]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Problem:
    """What a criterion needs besides the layout: each inverse member's section data for the
    sensor map A, and the robust criteria's model.

    Attributes:
      forms: section-strain form of each inverse member, "end" (6 parameters) or
        "distributed" (8) (static).
      eig_method: eigenvalue back end of the gap, "lapack" or "kernel" (static).
      radius, nu, m_y, m_z, length: (n_members,) outer radius R (mm), Poisson's ratio, shear
        ratios (mm^2) and length L (mm) of each inverse member.
      robust: the robust criteria's model (:class:`jifem.placement.criteria.RobustModel`), or
        None when no robust criterion is used.
      fail_safe: K (static): the conditioning criteria (cond, sigma_min, logdet) at their worst
        over the loss of any K gratings (a lost grating: its row of A zero); the robust criteria
        take theirs from ``robust.fail_safe``.
    """

    forms: tuple = dataclasses.field(metadata=dict(static=True))
    eig_method: str = dataclasses.field(metadata=dict(static=True))
    radius: Array
    nu: Array
    m_y: Array
    m_z: Array
    length: Array
    robust: Any = None
    fail_safe: int = dataclasses.field(default=0, metadata=dict(static=True))

    @property
    def form(self) -> str:
        """The form of a one-member problem (the first member's)."""
        return self.forms[0]

    @property
    def n_members(self) -> int:
        return len(self.forms)


def problem_of(placement: PlacementProblem, *, eig_method: str | None = None,
               robust: Any = None, fail_safe: int = 0) -> Problem:
    """The :class:`Problem` of a :class:`~jifem.placement.problem.PlacementProblem` (build
    time): its inverse members' sections, materials, lengths and forms.

    Raises:
      ValueError: on an unknown form or eigenvalue method.
    """
    warn_if_x32("jifem.placement.registry.problem_of")
    for f in placement.forms:
        check_form(f)
    eig_method = conditioning.default_eig_method() if eig_method is None else eig_method
    if eig_method not in conditioning.EIG_METHODS:
        raise ValueError(f"unknown eigenvalue method {eig_method!r}; choose from "
                         f"{conditioning.EIG_METHODS}")
    frame = placement.inverse
    rows = []
    for m in range(frame.n_members):
        sec, mat = member_properties(frame, m)
        m_y, m_z = shear_ratios(sec, mat)
        rows.append((float(sec.R), float(mat.nu), float(m_y), float(m_z)))
    r, nu, my, mz = (np.asarray(c) for c in zip(*rows))
    f = jnp.result_type(float)
    length = np.asarray(member_axes(frame, np)[0])
    return Problem(forms=tuple(placement.forms), eig_method=eig_method,
                   radius=jnp.asarray(r, f), nu=jnp.asarray(nu, f), m_y=jnp.asarray(my, f),
                   m_z=jnp.asarray(mz, f), length=jnp.asarray(length, f), robust=robust,
                   fail_safe=rc.check_fail_safe(fail_safe))


def make_problem(form: str, *, eig_method: str | None = None, robust: Any = None,
                 fail_safe: int = 0, **tube) -> Problem:
    """A :class:`Problem` for one tube (default: the paper's cantilever), ``form`` its
    member's form; ``tube`` as :func:`jifem.placement.problem.tube_problem` (section,
    material, length; no forward solve is needed for the A-matrix criteria).

    Raises:
      ValueError: on an unknown form or eigenvalue method.
    """
    check_form(form)
    return problem_of(_Geometry(inverse=tube_frame(**tube), forms=(form,)),
                      eig_method=eig_method, robust=robust, fail_safe=fail_safe)


class _Geometry(NamedTuple):
    """What :func:`problem_of` reads of a problem: the inverse frame and its forms."""

    inverse: Any
    forms: tuple


def matrices(sites: Sites, problem: Problem) -> list[Array]:
    """Sensor-to-parameter map A of each inverse member (paper convention, mm): a list of
    (n_sites, n_params of the member's form), the rows of other members' gratings zero (which
    changes none of the criteria: column scales, singular values, Gram matrix)."""
    out = []
    for m, form in enumerate(problem.forms):
        A = sensor_matrix(sites.x, sites.theta, sites.beta, form, radius=problem.radius[m],
                          nu=problem.nu[m], m_y=problem.m_y[m], m_z=problem.m_z[m])
        if problem.n_members > 1:
            A = A * (jnp.asarray(sites.member) == m)[:, None].astype(A.dtype)
        out.append(A)
    return out


def matrix(sites: Sites, problem: Problem) -> Array:
    """Sensor-to-parameter map A of a one-member problem's layout (mm); (m, n_params).

    Raises:
      ValueError: on a problem of several members (use :func:`matrices`).
    """
    if problem.n_members != 1:
        raise ValueError(f"matrix: the problem has {problem.n_members} members; use matrices()")
    return matrices(sites, problem)[0]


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


def _worst(fn, reduce, sense):
    """A per-member criterion over a frame: one member's value, or ``reduce`` of them; with
    ``p.fail_safe = K`` its worst (the largest for ``sense`` "min", else the smallest) over the
    loss of any K gratings (their rows of A zero)."""
    def intact(s, p, w=None):
        As = matrices(s, p)
        if w is not None:
            As = [A * w[:, None] for A in As]
        vals = [fn(A) for A in As]
        return vals[0] if len(vals) == 1 else reduce(jnp.stack(vals))

    def value(s, p):
        if not p.fail_safe:
            return intact(s, p)
        w = jnp.asarray(rc.loss_weights(int(s.x.shape[0]), p.fail_safe), p.radius.dtype)
        vals = jax.vmap(lambda wk: intact(s, p, wk))(w)
        vals = jnp.where(jnp.isnan(vals), jnp.inf if sense == "min" else -jnp.inf, vals)
        return jnp.max(vals) if sense == "min" else jnp.min(vals)
    return value


_cond = _worst(conditioning.cond, jnp.max, "min")
_soft_log_cond = _worst(conditioning.soft_log_cond, jnp.max, "min")
_sigma_min = _worst(conditioning.sigma_min, jnp.min, "max")
_soft_sigma_min = _worst(conditioning.soft_sigma_min, jnp.min, "max")
_logdet = _worst(conditioning.logdet, jnp.sum, "max")


def _robust_model(p: Problem) -> rc.RobustModel:
    if p.robust is None:
        raise ValueError("the robust criteria need a robust model: registry.problem_of(..., "
                         "robust=jifem.placement.criteria.robust_model(problem, members, key))")
    return p.robust


def _robust(s, p):
    return rc.error_norm(s, _robust_model(p))


def _ratio(smooth):
    f = rc.soft_worst_ratio if smooth else rc.worst_ratio

    def fn(s, p):
        return f(s, _robust_model(p))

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
    # Exactly row-order invariant: draws follow the gratings' positions (jifem.placement.criteria).
    "robust": Criterion(_robust, _robust, "min", True, "mm",
                        "95th percentile of the output error's norm under misplacement and "
                        "noise (a tube's tip: |(dv, dw)|), worst over the load cases"),
    "robust_relative": Criterion(_ratio(False), _ratio(True), "min", True, "-",
                                 "worst over loads and dofs of the error statistic (p95) / "
                                 "the RMS of the reference value"),
    "robust_ratio": Criterion(_ratio(False), _ratio(True), "min", True, "-",
                              "worst over loads and dofs of the error statistic (p95) / the "
                              "baseline layout's"),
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
    """Whether criterion ``name`` is defined at this layout and problem (outside jit): one
    member with a square A for the gap, a robust model for the robust criteria (against the
    reference for robust_relative, a baseline for robust_ratio)."""
    rm = problem.robust
    if name in ("robust", "robust_relative", "robust_ratio") and rm is None:
        return False
    if name in ("robust_relative", "robust_ratio") and rm.baseline is None:
        return False
    if name in ("robust_relative", "robust_ratio") and (name == "robust_relative") != (
            rm.against == "reference"):
        return False
    if get(name).needs_square:
        return problem.n_members == 1 and int(sites.x.shape[0]) == FORMS[problem.form]
    return True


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
