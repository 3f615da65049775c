"""The paper's Table 1 recomputed: eigenvalue gap f(A) (eq. 24), condition numbers and the
eigenvalues of the sensor matrix A of layouts C1-C4 (paper convention: mm, k2 = 0.531, rows in
the printed sensor order)."""

from __future__ import annotations

import numpy as np

from jifem import conditioning, paper
from jifem.section_fits import sites_matrix

__all__ = ["table1"]


def table1(method: str | None = None) -> dict:
    """Gap, condition numbers and eigenvalues of the paper's layouts, keyed "C1".."C4".

    Args:
      method: eigenvalue back end (:data:`jifem.conditioning.EIG_METHODS`); None: the default.

    Returns:
      {layout: {"gap", "cond", "cond_scaled", "sigma_min", "logdet", "form", "paper_gap",
      "eigenvalues"}}; eigenvalues as [re, im] pairs sorted by modulus, then by imaginary
      part.
    """
    out = {}
    for name in sorted(paper.LAYOUTS):
        A = sites_matrix(paper.layout_sites(name), paper.section(), paper.material(),
                         paper.LAYOUT_FORM[name])
        w, _ = conditioning.eigenvalues(A, method)
        w = np.asarray(w)
        w = w[np.lexsort((w.imag, np.abs(w)))]
        out[name] = {
            "gap": float(conditioning.eig_gap(A, method)),
            "cond": float(conditioning.cond_raw(A)),
            "cond_scaled": float(conditioning.cond(A)),
            "sigma_min": float(conditioning.sigma_min(A)),
            "logdet": float(conditioning.logdet(A)),
            "form": paper.LAYOUT_FORM[name],
            "paper_gap": paper.PAPER_GAP[name],
            "eigenvalues": [[float(z.real), float(z.imag)] for z in w],
        }
    return out
