"""jifem: inverse-FEM shape sensing of beam and frame structures, and strain-sensor placement.

The public surface is what this module re-exports; anything else is private and may move. One rule:
the data types every layer passes around (frames, materials, sections, grating sites) and their
constructors are re-exported here; everything else is reached through its module or subpackage
(``jifem.sensors.strain_row``, ``jifem.section_fits.sensor_matrix``, ``jifem.forward.solve``,
``jifem.inverse.build_operator``, ``jifem.io.load_model``, ``jifem.paper.LAYOUTS``,
``jifem.uncertainty.perturbation``, ...), which are all imported here too. The command line
(:mod:`jifem.cli`) and the paper report (:mod:`jifem.report`) sit above the library and are not.
float64 is never switched on at import: call :func:`jifem.config.enable_x64` first.
"""

__version__ = "0.1.0"

from jifem import conditioning as conditioning
from jifem import config as config
from jifem import distributed as distributed
from jifem import eig as eig
from jifem import forward as forward
from jifem import frame as frame
from jifem import inverse as inverse
from jifem import io as io
from jifem import materials as materials
from jifem import optim as optim
from jifem import paper as paper
from jifem import placement as placement
from jifem import records as records
from jifem import section_fits as section_fits
from jifem import sections as sections
from jifem import sensors as sensors
from jifem import studies as studies
from jifem import uncertainty as uncertainty
from jifem.frame import Frame as Frame
from jifem.frame import make_frame as make_frame
from jifem.materials import Material as Material
from jifem.materials import isotropic as isotropic
from jifem.sections import CrossSection as CrossSection
from jifem.sections import solid_circle as solid_circle
from jifem.sections import tube as tube
from jifem.sensors import Sites as Sites
from jifem.sensors import make_sites as make_sites
from jifem.sensors import sites_from_degrees as sites_from_degrees
