"""jifem: inverse-FEM shape sensing of beam and frame structures, and strain-sensor placement.

The public surface is what this module re-exports; anything else is private and may move. One rule:
the data types every layer passes around (frames, materials, sections, grating sites) and their
constructors are re-exported here; everything else is reached through its module or subpackage
(``jifem.sensors.strain_row``, ``jifem.section_fits.sensor_matrix``, ``jifem.forward.solve``,
``jifem.inverse.build_operator``, ``jifem.io.load_model``, ``jifem.paper.LAYOUTS``,
``jifem.uncertainty.perturbation``, ...), each imported on its first use (``jifem._lazy``: importing
``jifem`` or one light module of it imports no JAX, so the command line answers ``--help`` at
once). The command line
(:mod:`jifem.cli`) and the paper report (:mod:`jifem.report`) sit above the library and are not.
float64 is never switched on at import: call :func:`jifem.config.enable_x64` first.
"""

__version__ = "0.1.0"

from jifem._lazy import lazy_exports as _lazy_exports

#: Every public name and where it lives; imported on first use (jifem._lazy).
_EXPORTS = {
    "conditioning": "jifem.conditioning",
    "config": "jifem.config",
    "distributed": "jifem.distributed",
    "eig": "jifem.eig",
    "forward": "jifem.forward",
    "frame": "jifem.frame",
    "inverse": "jifem.inverse",
    "io": "jifem.io",
    "materials": "jifem.materials",
    "optim": "jifem.optim",
    "paper": "jifem.paper",
    "placement": "jifem.placement",
    "records": "jifem.records",
    "section_fits": "jifem.section_fits",
    "sections": "jifem.sections",
    "sensors": "jifem.sensors",
    "studies": "jifem.studies",
    "uncertainty": "jifem.uncertainty",
    "Frame": "jifem.frame:Frame",
    "make_frame": "jifem.frame:make_frame",
    "Material": "jifem.materials:Material",
    "isotropic": "jifem.materials:isotropic",
    "CrossSection": "jifem.sections:CrossSection",
    "solid_circle": "jifem.sections:solid_circle",
    "tube": "jifem.sections:tube",
    "PointSensors": "jifem.sensors:PointSensors",
    "make_point_sensors": "jifem.sensors:make_point_sensors",
    "Sites": "jifem.sensors:Sites",
    "make_sites": "jifem.sensors:make_sites",
    "sites_from_degrees": "jifem.sensors:sites_from_degrees",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = _lazy_exports(__name__, _EXPORTS)
