"""The plausibility checks of a user's inputs, from physics and geometry (docs/checks.md).

Each check has a name in :data:`CHECKS`; a model file silences the ones its user knows better
about with ``[checks] off = ["name", ...]`` (a genuinely stubby beam, small angles meant in
degrees). The functions here are plain numpy, run once when a file is read:

- :func:`short_members`: a member shorter than a few diameters of its section is not a beam (the
  lengths are likely in metres while R and t are in mm).
- :func:`angle_range`: an angle outside its documented range (theta in [-360, 360] deg, beta in
  [-90, 90] deg) is refused, naming where it was written.
- :func:`likely_radians`: a set of degree angles that are all small multiples of pi/12 (and not
  all zero) was likely written in radians.
- :func:`large_deflection`: reconstructed displacements beyond a fraction of the span, or
  rotations beyond the small-rotation range, that the elements cannot represent.
- :func:`wavelength_like`: strains that all sit near 1500-1600 with a microstrain unit are likely
  Bragg wavelengths in nm.
"""

from __future__ import annotations

import difflib

import numpy as np

__all__ = ["CHECKS", "MIN_LENGTH_OVER_DIAMETER", "THETA_RANGE_DEG", "BETA_RANGE_DEG",
           "RADIAN_STEP", "RADIAN_TOLERANCE", "MAX_DEFLECTION_OVER_SPAN", "MAX_ROTATION_RAD",
           "WAVELENGTH_LIKE_MICROSTRAIN", "NEAR_SINGULAR_COND", "check_names", "short_members",
           "angle_range", "likely_radians", "radians_message", "large_deflection",
           "wavelength_like"]

#: Every check that a model file's ``[checks] off`` may name, and what it catches.
CHECKS = {
    "short-member": "a member shorter than MIN_LENGTH_OVER_DIAMETER diameters of its section "
                    "(lengths in metres, R and t in mm)",
    "radian-angles": "grating angles (deg) that are all small multiples of pi/12 (written in "
                     "radians)",
    "large-deflection": "a reconstructed displacement beyond MAX_DEFLECTION_OVER_SPAN of the "
                        "span, or a rotation beyond MAX_ROTATION_RAD (jifem sense: a warning, "
                        "refused with --strict)",
    "wavelength-strains": "strains that all lie in WAVELENGTH_LIKE_MICROSTRAIN with the unit "
                          "microstrain (a file of wavelengths in nm; jifem sense: a warning, "
                          "refused with --strict)",
}
#: Least member length over the outer diameter of its section (a beam, not a disc).
MIN_LENGTH_OVER_DIAMETER = 2.0
#: Documented ranges of a grating's angles, deg.
THETA_RANGE_DEG = (-360.0, 360.0)
BETA_RANGE_DEG = (-90.0, 90.0)
#: Angles that are all multiples k * RADIAN_STEP (|k| <= 24, i.e. |angle| <= 2 pi) within
#: RADIAN_TOLERANCE are likely radians (pi/3 = 1.0472, pi/4 = 0.7854, 2 pi/3 = 2.0944, ...).
RADIAN_STEP = np.pi / 12.0
RADIAN_TOLERANCE = 2e-3
#: Small-deflection range the elements assume: |u, v, w| <= this fraction of the span, and
#: |theta_x, theta_y, theta_z| <= MAX_ROTATION_RAD.
MAX_DEFLECTION_OVER_SPAN = 0.2
MAX_ROTATION_RAD = 0.3
#: Strains, microstrain, that look like Bragg wavelengths in nm (C and L bands and around).
WAVELENGTH_LIKE_MICROSTRAIN = (1450.0, 1650.0)
#: Scaled condition number of a grating fit beyond which a layout is reported as near-singular
#: (the paper's Table 1 layouts: 4 to 640).
NEAR_SINGULAR_COND = 1e3


def check_names(names, where: str) -> frozenset:
    """The check names of a ``[checks] off`` list, each one of :data:`CHECKS`.

    Raises:
      ValueError: not a list of strings, or an unknown name (with the nearest valid one).
    """
    if isinstance(names, str):
        names = [names]
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise ValueError(f"{where} off must be an array of check names, got {names!r}")
    for n in names:
        if n not in CHECKS:
            close = difflib.get_close_matches(n, list(CHECKS), n=1, cutoff=0.6)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ValueError(f"{where} off names no check {n!r}{hint} (checks: "
                             f"{', '.join(CHECKS)}; docs/checks.md)")
    return frozenset(names)


def _silence(check: str) -> str:
    return (f"if this is meant, silence the check with [checks] off = [\"{check}\"] "
            "(docs/checks.md)")


def short_members(lengths, radii, where=lambda i: f"member {i}") -> None:
    """Refuse a member shorter than :data:`MIN_LENGTH_OVER_DIAMETER` diameters (check
    "short-member").

    Args:
      lengths: (n_members,) mm. radii: (n_members,) outer radius of each member's section, mm.
      where: member index -> how the file names it.

    Raises:
      ValueError: naming the first such member, its L and R.
    """
    ratio = np.asarray(lengths, float) / (2.0 * np.asarray(radii, float))
    bad = np.flatnonzero(ratio < MIN_LENGTH_OVER_DIAMETER)
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"{where(i)}: L = {float(lengths[i]):.6g} mm is only {ratio[i]:.3g} diameters of its "
            f"section (R = {float(radii[i]):.6g} mm); a beam is at least "
            f"{MIN_LENGTH_OVER_DIAMETER:g} diameters long: are the lengths (nodes, x) in metres "
            f"while R and t are in mm? Lengths are in mm; {_silence('short-member')}")


def angle_range(value: float, key: str, where: str) -> float:
    """``value`` (deg) of the angle ``key`` ("theta" or "beta"), refused outside its documented
    range (:data:`THETA_RANGE_DEG`, :data:`BETA_RANGE_DEG`).

    Raises:
      ValueError: naming ``where``, the key and the value.
    """
    lo, hi = THETA_RANGE_DEG if key.startswith("theta") else BETA_RANGE_DEG
    if not lo <= value <= hi:
        what = ("circumferential position" if key.startswith("theta")
                else "grating angle from the member axis")
        raise ValueError(f"{where} {key} = {value:g} deg lies outside {lo:g} to {hi:g} deg (the "
                         f"{what}, in degrees)")
    return value


def likely_radians(angles_deg) -> bool:
    """True when every angle is k pi/12 with |k| <= 24 (within :data:`RADIAN_TOLERANCE`) and
    not all are zero: degree values written in radians (check "radian-angles")."""
    a = np.asarray(angles_deg, float).ravel()
    if a.size == 0 or not np.any(np.abs(a) > RADIAN_TOLERANCE):
        return False
    k = np.round(a / RADIAN_STEP)
    return bool(np.all(np.abs(k) <= 24) and np.all(np.abs(a - k * RADIAN_STEP)
                                                   <= RADIAN_TOLERANCE))


def radians_message(what: str, angles_deg) -> str:
    """The message of check "radian-angles" for the angles of ``what`` (``angles_deg``: as
    written in the file, which should be deg)."""
    a = np.asarray(angles_deg, float).ravel()
    shown = ", ".join(f"{v:g}" for v in sorted(set(np.round(a, 7).tolist()))[:6])
    return (f"{what}: every angle ({shown}) is a small multiple of pi/12 = {RADIAN_STEP:.6g}: "
            f"they look like radians, but angles are in degrees (e.g. 2.0944 rad = 120 deg)")


def large_deflection(u, span: float, dofs, what=lambda k, j: f"sample {k}, column {j}"
                     ) -> tuple[str, int]:
    """The first reconstructed value beyond the small-deflection range (check
    "large-deflection") as a message ("" when every value is within it), and the number of
    samples beyond it.

    Args:
      u: (n_samples, n_out) displacements (mm) and rotations (rad); ``dofs``: (n_out,) the dof of
        each column, 0-5 (u, v, w, theta_x, theta_y, theta_z). span: the structure's size, mm.
      what: (sample row, column) -> how to name that value.

    NaN values (a sample left unobservable by gratings not read, named by ``sense``'s status
    column) are not beyond the range.
    """
    u = np.asarray(u, float)
    dofs = np.asarray(dofs)
    limit = np.where(dofs < 3, MAX_DEFLECTION_OVER_SPAN * span, MAX_ROTATION_RAD)
    over = np.abs(u) > limit  # inf counts; NaN is a sample left unobservable (its status says so)
    if not over.any():
        return "", 0
    k, j = np.argwhere(over)[0]
    if dofs[j] < 3:
        beyond = (f"{u[k, j]:.6g} mm, beyond {MAX_DEFLECTION_OVER_SPAN:g} of the span "
                  f"({span:.6g} mm)")
    else:
        beyond = f"{u[k, j]:.6g} rad, beyond {MAX_ROTATION_RAD:g} rad"
    return (f"{what(k, j)} = {beyond}: outside the small-deflection range the elements assume; "
            "are the strain unit and the grating angles right?"), int(over.any(axis=1).sum())


def wavelength_like(lowest: float, highest: float) -> bool:
    """True when every strain of a file, microstrain, lies in
    :data:`WAVELENGTH_LIKE_MICROSTRAIN` (check "wavelength-strains")."""
    lo, hi = WAVELENGTH_LIKE_MICROSTRAIN
    return bool(lo <= lowest and highest <= hi)
