"""jifem: inverse-FEM shape sensing of beam and frame structures, and strain-sensor placement.

The public surface is what this module re-exports; anything else is private and may move.
float64 is never switched on at import: call :func:`jifem.config.enable_x64` first.
"""

__version__ = "0.1.0"

from jifem import config as config
from jifem import conditioning as conditioning
from jifem import eig as eig
from jifem import forward as forward
from jifem import inverse as inverse
from jifem import optim as optim
from jifem import paper as paper
from jifem import placement as placement
from jifem import perturbation as perturbation
from jifem import studies as studies
from jifem.frame import Frame as Frame
from jifem.frame import make_frame as make_frame
from jifem.frame import member_axes as member_axes
from jifem.materials import Material as Material
from jifem.materials import isotropic as isotropic
from jifem.section_fits import FORMS as FORMS
from jifem.section_fits import basis as basis
from jifem.section_fits import fit_operator as fit_operator
from jifem.section_fits import fit_parameters as fit_parameters
from jifem.section_fits import section_strains as section_strains
from jifem.section_fits import sensor_matrix as sensor_matrix
from jifem.section_fits import shear_ratios as shear_ratios
from jifem.section_fits import sites_matrix as sites_matrix
from jifem.section_fits import solve_parameters as solve_parameters
from jifem.sections import CrossSection as CrossSection
from jifem.sections import solid_circle as solid_circle
from jifem.sections import tube as tube
from jifem.sensors import Sites as Sites
from jifem.sensors import make_sites as make_sites
from jifem.sensors import sites_from_degrees as sites_from_degrees
from jifem.sensors import strain_row as strain_row
from jifem.sensors import strain_to_wavelength as strain_to_wavelength
from jifem.sensors import wavelength_to_strain as wavelength_to_strain
