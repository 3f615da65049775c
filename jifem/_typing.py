"""Type aliases and the unit convention used throughout jifem.

Units (docs/reference.md section 0): lengths mm, forces N, moduli and stresses MPa, moments N*mm, angles rad.
Degrees appear only at the edges (command line, tables, plots).

Shape names used in docstrings:
  n_sites     number of strain gratings (sensors)
  n_params    parameters of a section-strain form (6 end-load, 8 distributed-load)
  n_nodes, n_members, n_dof (= 6 * n_nodes)
  batch       any leading batch shape
"""

from __future__ import annotations

import jax
import jax.typing

__all__ = ["Array", "ArrayLike"]

Array = jax.Array
ArrayLike = jax.typing.ArrayLike
