"""The PNG figures of the paper report: deflection curves (Tables 2-4), the layouts, the
placement search's convergence, the Monte-Carlo error distributions (Tables 5-7) and the wing
frame's main spar. matplotlib is optional (``pip install jifem[plot]``)."""

from __future__ import annotations

import importlib.util
import pathlib

import numpy as np

from jifem import paper, plotting
from jifem.studies.suite import PaperStudies

__all__ = ["NO_MATPLOTLIB", "make_figures"]

#: The report's note when matplotlib is missing.
NO_MATPLOTLIB = ("matplotlib is not installed (`pip install jifem[plot]`): the report has no "
                 "figures.")


def make_figures(studies: PaperStudies, out: pathlib.Path) -> tuple[list[str], str]:
    """Write the PNG figures into ``out``; returns (paths, note). Without matplotlib:
    ([], :data:`NO_MATPLOTLIB`)."""
    if importlib.util.find_spec("matplotlib") is None:
        return [], NO_MATPLOTLIB
    files = []
    for case in paper.LOAD_CASES:
        c = studies.noise_free.curves[case]
        curves = {"forward reference": c["reference"][:, 1:3]}
        curves.update({f"iFEM {n}": c[n][:, 1:3] for n in paper.LAYOUT_ORDER})
        title = f"Load {case}: {paper.LOAD_CASE_NAMES[case].split(' (')[0]}, noise-free"
        fig, axes = plotting.plot_deflection(c["x"], curves, dofs=("v", "w"), title=title)
        for ax in axes:  # the reference on top, dashed, so exact layouts do not hide it
            ax.lines[0].set(color="k", ls="--", lw=2.0, zorder=5)
        axes[0].legend(fontsize=8)
        files.append(plotting.save(fig, out / f"deflection_{case}.png"))
    layouts = {n: np.asarray(paper.LAYOUTS[n], float) for n in paper.LAYOUT_ORDER}
    for r in studies.placement.results.values():
        layouts[f"{r['label']} (gap {r['gap']:.1f})"] = np.asarray(r["layout"])
    fig, _ = plotting.plot_layouts(layouts, length=paper.LENGTH, radius=paper.RADIUS)
    files.append(plotting.save(fig, out / "layouts.png"))
    fig, _ = plotting.plot_convergence(studies.placement.histories,
                                       ylabel="best gap f(A) (paper units)")
    files.append(plotting.save(fig, out / "convergence.png"))
    for case in paper.LOAD_CASES:
        errors = {**studies.robustness.errors[case], **studies.placement_robustness.errors[case]}
        fig, ax = plotting.plot_error_distributions(errors, xlabel="tip error |(dv, dw)| (mm)")
        ax.set_title(f"Load {case}: {studies.meta['draws']} draws")
        fig.tight_layout()
        files.append(plotting.save(fig, out / f"errors_{case}.png"))
    wing = studies.wing
    names = list(wing.steps)
    curves = {"forward (ours)": np.stack([wing.steps[k]["line"][:, 1] for k in names], 1)}
    markers = {f"iFEM {n} at the 16 nodes": (
        wing.eval_x, np.stack([wing.steps[k]["nodes"][n][:, 1] for k in names], 1))
        for n in wing.results["layouts"]}
    fig, axes = plotting.plot_deflection(wing.s, curves, markers=markers,
                                         dofs=tuple(f"v, {k}" for k in names),
                                         title="Wing frame, main spar: forward and iFEM at "
                                               "the 16 RMSD nodes (global, noise-free)")
    for ax in axes:
        for ln in ax.lines[1:]:
            if "C4" in ln.get_label():
                ln.set(marker="x", ms=6)
    axes[0].legend(fontsize=8)
    files.append(plotting.save(fig, out / "wing.png"))
    return files, ""
