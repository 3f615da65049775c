"""Requests the command line refuses at once, with the reason (docs/checks.md): flags that mean
nothing in the chosen mode, a threshold that is not a number, a spacing no layout can meet, more
gratings than the search can hold."""

from __future__ import annotations

import math

from jifem.names import FORMS, SENSOR_KINDS

__all__ = ["GRATINGS_PER_PARAMETER", "max_gratings", "refuse_flags", "check_threshold",
           "check_gratings", "check_spacing", "sensor_request", "sensors_arg", "restarts"]

#: The search holds at most this many gratings per parameter of a member's form (a member's
#: least-squares fit gains little beyond a few times its parameter count, and each grating is
#: three coordinates of every particle).
GRATINGS_PER_PARAMETER = 16


def max_gratings(n_members: int = 1) -> int:
    """Most gratings a search holds on ``n_members`` members (the richer form's parameters)."""
    return GRATINGS_PER_PARAMETER * max(FORMS.values()) * int(n_members)


def refuse_flags(args, mode: str, flags: dict) -> None:
    """Refuse every flag of ``flags`` ({--flag: value when not given}) that was given, as
    meaningless in ``mode``."""
    for flag, unset in flags.items():
        v = getattr(args, flag.lstrip("-").replace("-", "_"))
        if v is not None and v != unset:
            raise ValueError(f"{flag} means nothing {mode}; leave it out")


def check_threshold(threshold) -> None:
    """Refuse a --threshold that is not a finite number."""
    if threshold is not None and not math.isfinite(threshold):
        raise ValueError(f"--threshold must be a finite number, got {threshold}")


def restarts(n, budget) -> int:
    """``--restarts``: the flag's value (refused below 0), else
    :data:`jifem.placement.presets.RESTARTS` under ``--budget`` and 0 without one."""
    from jifem.placement.presets import RESTARTS  # noqa: PLC0415 (plain Python)

    if n is None:
        return RESTARTS if budget is not None else 0
    if n < 0:
        raise ValueError(f"--restarts must be >= 0, got {n}")
    return int(n)


def check_gratings(n: int, n_members: int, flag: str = "--gratings") -> None:
    """Refuse fewer than one grating or more than :func:`max_gratings` on ``n_members``."""
    top = max_gratings(n_members)
    if n < 1:
        raise ValueError(f"{flag} must be >= 1, got {n}")
    if n > top:
        raise ValueError(f"{flag} {n}: the search holds at most {top} gratings on "
                         f"{n_members} member(s) ({GRATINGS_PER_PARAMETER} per parameter of the "
                         f"{max(FORMS.values())}-parameter form, per member)")


def check_spacing(min_spacing: float, n_gratings: int, spans, radii) -> None:
    """Refuse a --min-spacing that no layout of ``n_gratings`` can meet.

    Two gratings of one member are at most sqrt(span^2 + (pi R)^2) apart on its surface (the
    span of x it may use; half the circumference). When some member must carry two gratings
    (more gratings than members) and the spacing exceeds that distance on every member, no
    layout meets it.

    Args:
      min_spacing: mm. spans: (n_members,) usable axial span of each member, mm. radii:
        (n_members,) outer radius, mm.
    """
    if not min_spacing > 0:
        return
    import numpy as np  # noqa: PLC0415  (jifem --help imports no numpy)

    spans, radii = np.asarray(spans, float), np.asarray(radii, float)
    if n_gratings <= spans.size:
        return
    far = float(np.max(np.hypot(spans, np.pi * radii)))
    if min_spacing > far:
        raise ValueError(f"--min-spacing {min_spacing:g} mm: no layout can meet it: two "
                         f"gratings of one member are at most {far:.4g} mm apart (the axial span "
                         f"they may use and half the circumference), and {n_gratings} gratings "
                         f"on {spans.size} member(s) put two on one")


def sensor_request(text: str, flag: str = "--sensors") -> dict:
    """{kind: count} of ``kind:count[,kind:count]`` (e.g. ``displacement:1``): the point
    sensors a search places beside the gratings; refused at once with the reason."""
    out = {}
    for part in (p.strip() for p in str(text).split(",")):
        kind, sep, count = part.partition(":")
        kind = kind.strip()
        if not sep or kind not in SENSOR_KINDS:
            raise ValueError(f"{flag} {text!r}: give kind:count for kinds {list(SENSOR_KINDS)} "
                             "(e.g. displacement:1), comma-separated")
        try:
            n = int(count)
        except ValueError:
            n = -1
        if n < 1 or kind in out:
            raise ValueError(f"{flag} {text!r}: each kind once, with a count >= 1 (got "
                             f"{part!r})")
        out[kind] = n
    return out


def sensors_arg(text: str):
    """``--sensors``' type: a number (the tube's gratings) or ``kind:count[,...]`` (point
    sensors, :func:`sensor_request`); argparse refuses anything else (no JAX imported)."""
    import argparse  # noqa: PLC0415

    try:
        return int(text)
    except ValueError:
        pass
    try:
        return sensor_request(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"a number of gratings, or {e}".replace(
            f"--sensors {text!r}: ", "")) from None
