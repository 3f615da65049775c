"""Uncertainty: the perturbation model (paper eq. 29), the Monte-Carlo chain that samples it,
its analytic moments, and the standard deviations of a reconstruction from measured strains.

:mod:`~jifem.uncertainty.perturbation` (standardised draws, how they act on sites and strains),
:mod:`~jifem.uncertainty.sampling` (one draw: perturb -> forward strains -> noise -> operator),
:mod:`~jifem.uncertainty.moments` (the same propagated analytically, no draws) and
:mod:`~jifem.uncertainty.measured` (``jifem sense --uncertainty``).
"""

from jifem.uncertainty.measured import UNCERTAINTIES as UNCERTAINTIES
from jifem.uncertainty.measured import check_uncertainty as check_uncertainty
from jifem.uncertainty.measured import measured_std as measured_std
from jifem.uncertainty.measured import strain_jacobian_map as strain_jacobian_map
from jifem.uncertainty.moments import Moments as Moments
from jifem.uncertainty.moments import SiteSensitivity as SiteSensitivity
from jifem.uncertainty.moments import abs_quantile as abs_quantile
from jifem.uncertainty.moments import entry_quantiles as entry_quantiles
from jifem.uncertainty.moments import folded_mean as folded_mean
from jifem.uncertainty.moments import half_widths as half_widths
from jifem.uncertainty.moments import output_moments as output_moments
from jifem.uncertainty.moments import quadrature_moments as quadrature_moments
from jifem.uncertainty.moments import setup_moments as setup_moments
from jifem.uncertainty.moments import site_sensitivities as site_sensitivities
from jifem.uncertainty.perturbation import NO_PERTURBATION as NO_PERTURBATION
from jifem.uncertainty.perturbation import Draws as Draws
from jifem.uncertainty.perturbation import Perturbation as Perturbation
from jifem.uncertainty.perturbation import draw as draw
from jifem.uncertainty.perturbation import noisy as noisy
from jifem.uncertainty.perturbation import paper_perturbation as paper_perturbation
from jifem.uncertainty.perturbation import perturb_sites as perturb_sites
from jifem.uncertainty.sampling import QUANTILE as QUANTILE
from jifem.uncertainty.sampling import MonteCarloSetup as MonteCarloSetup
from jifem.uncertainty.sampling import draw_outputs as draw_outputs
from jifem.uncertainty.sampling import nominal_outputs as nominal_outputs
from jifem.uncertainty.sampling import outputs as outputs
