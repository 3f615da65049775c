"""jifem: inverse-FEM shape sensing of beam and frame structures, and strain-sensor placement."""

__version__ = "0.1.0"
