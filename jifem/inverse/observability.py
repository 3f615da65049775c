"""Which readings fix which dofs: the observability check of a mixed layout (build time).

A member's gratings read its section strains through its fit (paper eqs. 16-21); with fewer
gratings than its form's parameters, or a layout that cannot tell some apart (no tilted grating:
no torsion), the fit leaves directions of its section strains unread
(:func:`jifem.section_fits.null_fit`). Point sensors (displacement, rotation) read the shape,
so they may fix those directions: the inverse functional is then minimised over their
amplitudes too (:func:`jifem.inverse.operator.solve_maps`). This module says whether they do:

* :func:`null_dims` the unread directions of each member's fit (numerical rank, numpy);
* :func:`observability` an :class:`Observability` report: each member's unread section
  strains, the nodal dofs no reading fixes (a direction the functional does not charge once the
  nodes follow: :func:`jifem.inverse.operator.unread_system`, :data:`OBSERVED_TOL`), and, per
  point sensor, the dofs it alone fixes (those the others leave free);
* :func:`check_observable` the ValueError naming the unobserved dofs.

docs/sensor-kinds.md has a worked example (gratings without a tilted one, an inclinometer on
the twist).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np

from jifem.frame import Frame, member_properties
from jifem.inverse.operator import OBSERVED_TOL, unread_system
from jifem.inverse.plan import at_top_level, make_plan, per_member
from jifem.names import DOF_NAMES
from jifem.section_fits import basis, fit_rank, shear_ratios, sites_matrix
from jifem.sensors import SENSOR_KINDS, PointSensors, Sites

__all__ = ["STRAIN_NAMES", "Observability", "null_dims", "observability", "check_observable",
           "describe"]

#: The six section strains (docs/reference.md section 1), as a report names an unread one.
STRAIN_NAMES = ("e1 (axial)", "e2 (bending in x-z)", "e3 (bending in x-y)", "e4 (shear x-z)",
                "e5 (shear x-y)", "e6 (twist)")


class Observability(NamedTuple):
    """What the readings of a layout fix.

    Attributes:
      observable: every dof of the frame is fixed by the readings.
      unread: per member, the section strains its gratings leave unread (names of
        :data:`STRAIN_NAMES`, the largest part of each unread direction), () where none.
      unobserved: the dofs no reading fixes, as "node i dof" (global axes).
      fixed_by: {sensor name: dofs it alone fixes} (each point sensor: the dofs that become
        unobserved without it).
    """

    observable: bool
    unread: tuple
    unobserved: tuple
    fixed_by: dict


def null_dims(frame: Frame, sites: Sites, forms) -> tuple[int, ...]:
    """Per member, the directions of its fit its gratings leave unread: the form's parameter
    count minus the numerical rank of its column-scaled A (:func:`jifem.section_fits.fit_rank`;
    0 for ``"stations"`` members). Build time (numpy; concrete sites)."""
    forms = per_member(forms, frame.n_members, "forms")
    member = np.asarray(sites.member, int)
    out = []
    for m, f in enumerate(forms):
        if f == "stations":
            out.append(0)
            continue
        sec, mat = member_properties(frame, m)
        g = np.flatnonzero(member == m)
        on = Sites(x=np.asarray(sites.x)[g], theta=np.asarray(sites.theta)[g],
                   beta=np.asarray(sites.beta)[g], member=np.full(g.size, m))
        A = np.asarray(sites_matrix(on, sec, mat, f))
        out.append(int(A.shape[1] - fit_rank(A)))
    return tuple(out)


def _unread_names(frame, sites, forms, null) -> tuple:
    """Per member, the section strains of its unread directions (the largest weighted part of
    each at the member's middle)."""
    from jifem.frame import member_axes  # noqa: PLC0415
    from jifem.section_fits import null_fit  # noqa: PLC0415
    from jifem.inverse.elements import strain_weights  # noqa: PLC0415

    length = np.asarray(member_axes(frame, np)[0])
    w = np.sqrt(np.asarray(strain_weights(frame.section)))
    member = np.asarray(sites.member, int)
    out = []
    for m, (f, k) in enumerate(zip(forms, null)):
        if not k:
            out.append(())
            continue
        sec, mat = member_properties(frame, m)
        g = np.flatnonzero(member == m)
        on = Sites(x=np.asarray(sites.x)[g], theta=np.asarray(sites.theta)[g],
                   beta=np.asarray(sites.beta)[g], member=np.full(g.size, m))
        _, N, _ = null_fit(sites_matrix(on, sec, mat, f), k)
        m_y, m_z = shear_ratios(sec, mat)
        xs = np.linspace(0.0, length[m], 5)
        e = np.einsum("xkp,pz->xkz", np.asarray(basis(xs, f, m_y, m_z)), np.asarray(N))
        size = np.sqrt(np.sum(e * e, axis=0)) * (w[m] if w.ndim > 1 else w)[:, None]
        out.append(tuple(dict.fromkeys(STRAIN_NAMES[int(np.argmax(size[:, j]))]
                                       for j in range(k))))
    return tuple(out)


def _unobserved(frame, sites, forms, sensors, null, plan_kwargs) -> tuple:
    """The dofs moved by unread directions no reading fixes (numpy names)."""
    plan = make_plan(frame, sites, forms, sensors=sensors, null_dims=null, **plan_kwargs)
    Q, Gz = at_top_level(unread_system, plan, frame, sites.x, sites.theta, sites.beta, sensors)
    Q, Gz = np.asarray(Q), np.asarray(Gz)
    lam, vec = np.linalg.eigh(Q)
    modes = vec[:, lam <= OBSERVED_TOL]
    if modes.shape[1] == 0:
        return ()
    move = np.linalg.norm(Gz @ modes, axis=1)
    scale = max(float(np.max(np.abs(Gz))), np.finfo(float).tiny)
    hit = np.flatnonzero(move > 1e-8 * scale * np.sqrt(Gz.shape[1]))
    return tuple(f"node {i // 6} {DOF_NAMES[i % 6]}" for i in hit)


def observability(frame: Frame, sites: Sites, forms, sensors: PointSensors | None = None,
                  sensor_names=(), **plan_kwargs) -> Observability:
    """Which readings fix which dofs of a layout (build time; concrete sites and sensors).

    Args:
      frame, sites, forms: as :func:`jifem.inverse.plan.make_plan`.
      sensors: the point sensors (or None); sensor_names: their names (default "sensor i").
      plan_kwargs: further :func:`~jifem.inverse.plan.make_plan` keywords (elements,
        n_stations, solve; "global" only when a fit is under-determined).

    Returns:
      :class:`Observability`.
    """
    forms = per_member(forms, frame.n_members, "forms")
    plan_kwargs.pop("points", None)
    null = null_dims(frame, sites, forms)
    unread = _unread_names(frame, sites, forms, null)
    n_s = 0 if sensors is None else sensors.n_sensors
    names = tuple(sensor_names) or tuple(f"sensor {j}" for j in range(n_s))
    if not any(null):
        return Observability(True, unread, (), {n: () for n in names})
    unobserved = _unobserved(frame, sites, forms, sensors, null, plan_kwargs)
    fixed_by = {}
    for j, name in enumerate(names):
        rest = [i for i in range(n_s) if i != j]
        others = None if not rest else jax.tree_util.tree_map(
            lambda a: a if np.ndim(a) == 0 else np.asarray(a)[np.asarray(rest)], sensors)
        without = _unobserved(frame, sites, forms, others, null, plan_kwargs)
        fixed_by[name] = tuple(d for d in without if d not in unobserved)
    return Observability(not unobserved, unread, unobserved, fixed_by)


def describe(report: Observability, sensors: PointSensors | None = None) -> str:
    """One line per finding of a report (what ``jifem sense`` prints)."""
    lines = []
    for m, u in enumerate(report.unread):
        if u:
            lines.append(f"member {m}: its gratings leave {', '.join(u)} unread")
    for name, dofs in report.fixed_by.items():
        if dofs:
            lines.append(f"{name} fixes {', '.join(dofs)}")
    if report.unobserved:
        lines.append(f"no reading fixes {', '.join(report.unobserved)}")
    return "\n".join(lines)


def check_observable(report: Observability, where: str = "the layout") -> Observability:
    """``report`` when observable; otherwise a ValueError naming the unread section strains
    and the unobserved dofs, and what would fix them."""
    if report.observable:
        return report
    unread = "; ".join(f"member {m}'s gratings leave {', '.join(u)} unread"
                       for m, u in enumerate(report.unread) if u)
    kinds = " or ".join(SENSOR_KINDS)
    raise ValueError(f"{where} is not observable: {unread}, and no reading fixes "
                     f"{', '.join(report.unobserved)}; add gratings that read it (a tilted one "
                     f"for the twist) or a point sensor ({kinds}) on those dofs")
