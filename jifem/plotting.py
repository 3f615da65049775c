"""Figures (matplotlib, imported lazily). Functions take numpy data and return (fig, axes).

Angles arrive in degrees here (plots are an edge of the library); lengths in mm.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from jifem.uncertainty.statistics import QUANTILE

__all__ = ["BAND_SIGMAS", "plot_deflection", "plot_layouts", "plot_convergence",
           "plot_error_distributions", "plot_scaling", "save", "plot_frame_layouts"]


def _plt():
    import matplotlib  # noqa: PLC0415

    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        try:
            import matplotlib.pyplot as plt  # noqa: PLC0415

            return plt
        except ImportError:  # pragma: no cover
            matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    return plt


#: Half-width of the uncertainty band of :func:`plot_deflection`, in standard deviations.
BAND_SIGMAS = 2.0


def plot_deflection(x: np.ndarray, curves: Mapping[str, np.ndarray], *, title: str = "",
                    dofs=("v", "w"), markers: Mapping[str, tuple] | None = None,
                    bands: Mapping[str, np.ndarray] | None = None):
    """Deflection along a beam, one panel per dof, reconstructions with their uncertainty band.

    Args:
      x: (n_points,) positions along the beam, mm.
      curves: label -> (n_points, len(dofs)) displacements, mm (a line each).
      dofs: names of the columns.
      markers: optional label -> (x_points, values (n, len(dofs))) drawn as markers (e.g. RMSD nodes).
      bands: optional label (of ``curves``) -> (n_points, len(dofs)) standard deviations, mm
        (e.g. ``jifem sense --uncertainty``'s ``_std`` columns): the curve +-2 std is shaded in
        its colour (:data:`BAND_SIGMAS`).

    Returns:
      (fig, axes).

    Raises:
      ValueError: a band whose label is not a curve's.
    """
    plt = _plt()
    bands = dict(bands or {})
    unknown = sorted(set(bands) - set(curves))
    if unknown:
        raise ValueError(f"bands {unknown} have no curve; curves are {sorted(curves)}")
    fig, axes = plt.subplots(1, len(dofs), figsize=(4.2 * len(dofs), 3.4), squeeze=False)
    axes = axes[0]
    for label, y in curves.items():
        y = np.asarray(y)
        for k, ax in enumerate(axes):
            (line,) = ax.plot(x, y[:, k], label=label, lw=1.6)
            if label in bands:
                half = BAND_SIGMAS * np.asarray(bands[label])[:, k]
                ax.fill_between(x, y[:, k] - half, y[:, k] + half, color=line.get_color(),
                                alpha=0.2, lw=0, label=f"{label} +-{BAND_SIGMAS:g} std"
                                if k == 0 else None)
    for label, (xp, yp) in (markers or {}).items():
        yp = np.asarray(yp)
        for k, ax in enumerate(axes):
            ax.plot(xp, yp[:, k], "o", ms=4, mfc="none", label=label)
    for k, ax in enumerate(axes):
        ax.set_xlabel("x (mm)")
        ax.set_ylabel(f"{dofs[k]} (mm)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig, axes


def plot_layouts(layouts: Mapping[str, np.ndarray], *, length: float, radius: float,
                 seg: float = 0.035):
    """Gratings on the unrolled tube surface: x/L horizontally, theta vertically.

    Each grating is drawn as a short segment along its direction on the surface (its slope in
    these axis units is tan(beta) L / (pi R / 180), so 45-degree gratings look steep).

    Args:
      layouts: name -> (n_sites, 3) rows (x_over_L, theta_deg, beta_deg).
      length: member length L, mm; radius: outer radius R, mm.
    """
    plt = _plt()
    n = len(layouts)
    fig, axes = plt.subplots(n, 1, figsize=(6.5, 1.9 * n + 0.4), squeeze=False, sharex=True)
    aspect = (np.pi * radius / 180.0) / length  # surface mm per degree over L
    for ax, (name, rows) in zip(axes[:, 0], layouts.items()):
        rows = np.asarray(rows, float)
        ax.axvspan(0.2, 0.8, color="0.93", zorder=0)
        for i, (xl, th, be) in enumerate(rows):
            b = np.deg2rad(be)
            dx, dth = seg * np.cos(b), seg * np.sin(b) / aspect
            color = "C3" if abs(be) > 1e-9 else "C0"
            ax.plot([xl - dx / 2, xl + dx / 2], [th - dth / 2, th + dth / 2], color=color, lw=3)
            ax.annotate(str(i + 1), (xl, th), textcoords="offset points", xytext=(4, 4), fontsize=7)
        ax.set_ylim(-190, 190)
        ax.set_yticks([-180, -90, 0, 90, 180])
        ax.set_ylabel(f"{name}\ntheta (deg)")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlim(0, 1)
    axes[-1, 0].set_xlabel("x / L  (grey: the allowed band [L/5, 4L/5]; red: beta = 45 deg)")
    fig.tight_layout()
    return fig, axes[:, 0]


def plot_convergence(histories: Mapping[str, np.ndarray], *, ylabel: str = "best value",
                     logy: bool = False):
    """Best value against iteration; a (n_swarms, n_iter) history draws one thin line a swarm.

    Args:
      histories: label -> (n_iter,) or (n_swarms, n_iter).
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    for k, (label, h) in enumerate(histories.items()):
        h = np.atleast_2d(np.asarray(h, float))
        it = np.arange(h.shape[1])
        for row in h:
            ax.plot(it, row, color=f"C{k}", alpha=0.25 if h.shape[0] > 1 else 1.0, lw=0.8)
        ax.plot(it, h.max(axis=0) if h.shape[0] > 1 else h[0], color=f"C{k}", lw=2, label=label)
    ax.set_xlabel("iteration")
    ax.set_ylabel(ylabel)
    if logy:
        ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig, ax


def plot_error_distributions(errors: Mapping[str, np.ndarray], *, xlabel: str = "tip error (mm)",
                             bins: int = 40, logx: bool = True):
    """Histograms of Monte-Carlo errors, one per label (e.g. per layout), with their p95 marked.

    Args:
      errors: label -> (n_draws,) non-negative errors.
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.8, 3.6))
    all_pos = np.concatenate([np.asarray(e, float).ravel() for e in errors.values()])
    all_pos = all_pos[np.isfinite(all_pos) & (all_pos > 0)]
    if logx and all_pos.size:
        edges = np.geomspace(all_pos.min(), all_pos.max(), bins + 1)
    else:
        edges = bins
    for k, (label, e) in enumerate(errors.items()):
        e = np.asarray(e, float).ravel()
        ax.hist(e, bins=edges, histtype="step", lw=1.6, color=f"C{k}", label=label)
        ax.axvline(np.quantile(e, QUANTILE), color=f"C{k}", ls="--", lw=1)
    if logx:
        ax.set_xscale("log")
    ax.set_xlabel(xlabel + "  (dashed: 95th percentile)")
    ax.set_ylabel("draws")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig, ax


def plot_scaling(x: np.ndarray, series: Mapping[str, np.ndarray], *, xlabel: str, ylabel: str,
                 loglog: bool = True):
    """Scaling curves (e.g. time in seconds against batch size), one line per series; ``x`` and
    the series are plotted as given, in the units their labels name."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    for label, y in series.items():
        ax.plot(x, y, "o-", label=label)
    if loglog:
        ax.set_xscale("log")
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig, ax


def save(fig, path) -> str:
    """Save a figure as PNG (150 dpi) and close it; returns the path."""
    plt = _plt()
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return str(path)


def plot_frame_layouts(segments: np.ndarray, layouts: Mapping[str, tuple], span_errors:
                       Mapping[str, tuple], *, dof_names=("u", "v", "w"), title: str = ""):
    """Frame layouts on a plan view and unrolled, and the error along the span.

    Args:
      segments: (n_members, 2, 2) member end points in the plan (e.g. global x, z), mm.
      layouts: name -> (x (n,) along the span, mm; theta (n,) deg; beta (n,) deg).
      span_errors: name -> (x_points (n_pts,) mm, (n_pts, 3) error statistic, mm).

    Returns:
      (fig, axes): plan view, unrolled theta-x view, one error panel per dof.
    """
    plt = _plt()
    fig, axes = plt.subplots(2 + len(dof_names), 1, figsize=(8, 3 + 1.8 * (2 + len(dof_names))),
                             sharex=True)
    ax = axes[0]
    for (a, b) in np.asarray(segments):
        ax.plot([a[0], b[0]], [a[1], b[1]], color="0.6", lw=2, zorder=1)
    marks = ["o", "s", "^", "D"]
    offs = np.linspace(-12, 12, max(len(layouts), 1))
    for k, (name, (x, th, be)) in enumerate(layouts.items()):
        be = np.asarray(be)
        c = f"C{k}"
        ax.scatter(x, np.full_like(np.asarray(x, float), offs[k]), marker=marks[k % 4], s=18,
                   color=c, label=name, zorder=3)
        size = 18 + 62 * np.clip(np.abs(be), 0, 90) / 90  # 0 deg: 18, 45: 49, 90: 80
        axes[1].scatter(x, th, marker=marks[k % 4], s=size, color=c,
                        label=f"{name} (size: |beta|, 0-90 deg)", alpha=0.8)
    ax.set_ylabel("z (mm)")
    ax.set_title(title or "gratings on the frame (plan view)")
    ax.legend(fontsize=8, loc="upper right")
    axes[1].set_ylabel("theta (deg)")
    axes[1].set_ylim(-190, 190)
    axes[1].legend(fontsize=7, loc="upper right")
    for j, d in enumerate(dof_names):
        axj = axes[2 + j]
        for k, (name, (xp, err)) in enumerate(span_errors.items()):
            axj.plot(xp, np.asarray(err)[:, j], "-o", ms=3, color=f"C{k}", label=name)
        axj.set_ylabel(f"p95 |error {d}| (mm)")
        axj.grid(alpha=0.3)
    axes[2].legend(fontsize=8)
    axes[-1].set_xlabel("x along the span (mm)")
    for a in axes[:2]:
        a.grid(alpha=0.3)
    fig.tight_layout()
    return fig, axes
