"""The names a user picks among, as plain Python (no JAX): the command line's parser offers them as
choices without importing the library. Each library module that defines what a name means binds
it from here (``jifem.section_fits.FORMS``, ``jifem.inverse.SOLVES``, ...)."""

from __future__ import annotations

__all__ = ["FORMS", "SOLVES", "UNCERTAINTIES", "EIG_METHODS", "QUANTILE", "DEFAULT_TIMEOUT",
           "DOF_NAMES", "SENSOR_KINDS", "PRIORS", "DEFAULT_PRIOR"]

#: Section-strain forms and their parameter counts (end loads: 6; distributed loads: 8).
FORMS = {"end": 6, "distributed": 8}
#: How the inverse system is solved: all members at once, or section by section.
SOLVES = ("global", "sequential")
#: The error sources of a reconstruction's std: misplacement and noise, or noise only.
UNCERTAINTIES = ("full", "noise")
#: Eigenvalue back ends of the gap: the batched jnp kernel, or LAPACK's.
EIG_METHODS = ("kernel", "lapack")
#: The quantile of the robust criteria and reports (p95).
QUANTILE = 0.95
#: Seconds a process waits for the coordinator or another process (jifem.distributed).
DEFAULT_TIMEOUT = 300.0
#: The six dofs of a node, in order: displacements (mm) and rotations (rad).
DOF_NAMES = ("u", "v", "w", "theta_x", "theta_y", "theta_z")
#: Kinds of point sensor (jifem.sensors.PointSensors.kind indexes them).
SENSOR_KINDS = ("displacement", "rotation")
#: Priors of a record's parameters: random walk, integrated random walk (jifem.records).
PRIORS = ("rw", "irw")
#: The default prior: the integrated random walk follows a slowly varying load by its slope, so
#: it smooths 4.4-5.2x on a record sampled 50x faster than its load changes where the random walk
#: gives 2.5x (docs/records.md).
DEFAULT_PRIOR = "irw"
