"""Uncertainty: the perturbation model (paper eq. 29), one readout of a layout, the Monte-Carlo
chain that samples it, its analytic moments, the statistics over draws or moments, and the
standard deviation of a reconstruction from one strain sample.

:mod:`~jifem.uncertainty.perturbation` (standardised draws, how they act on sites and strains),
:mod:`~jifem.uncertainty.sampling` (one draw: perturb -> forward strains -> noise -> operator),
:mod:`~jifem.uncertainty.readout` (the one builder of a
:class:`~jifem.uncertainty.sampling.MonteCarloSetup`: sites on the chain, piece lengths, operator
rows), :mod:`~jifem.uncertainty.moments` (the same propagated analytically, no draws),
:mod:`~jifem.uncertainty.statistics` (quantile, mean and maximum over draws, RMSD, its analytic
quantile, the folded statistics, the soft maximum, report summaries) and
:mod:`~jifem.uncertainty.measured` (the std of a sample: ``jifem sense --uncertainty`` and
``jifem reconstruct``).
"""

from jifem.uncertainty.measured import UNCERTAINTIES as UNCERTAINTIES
from jifem.uncertainty.measured import check_uncertainty as check_uncertainty
from jifem.uncertainty.measured import measured_std as measured_std
from jifem.uncertainty.measured import output_std as output_std
from jifem.uncertainty.measured import setup_std as setup_std
from jifem.uncertainty.measured import strain_jacobian_map as strain_jacobian_map
from jifem.uncertainty.moments import Moments as Moments
from jifem.uncertainty.moments import ReadingCumulants as ReadingCumulants
from jifem.uncertainty.moments import SiteSensitivity as SiteSensitivity
from jifem.uncertainty.moments import entry_quantiles as entry_quantiles
from jifem.uncertainty.moments import half_widths as half_widths
from jifem.uncertainty.moments import output_moments as output_moments
from jifem.uncertainty.moments import quadrature_moments as quadrature_moments
from jifem.uncertainty.moments import quadrature_readings as quadrature_readings
from jifem.uncertainty.moments import setup_moments as setup_moments
from jifem.uncertainty.moments import site_sensitivities as site_sensitivities
from jifem.uncertainty.perturbation import NO_PERTURBATION as NO_PERTURBATION
from jifem.uncertainty.perturbation import Draws as Draws
from jifem.uncertainty.perturbation import Perturbation as Perturbation
from jifem.uncertainty.perturbation import draw as draw
from jifem.uncertainty.perturbation import noisy as noisy
from jifem.uncertainty.perturbation import paper_perturbation as paper_perturbation
from jifem.uncertainty.perturbation import perturb_sites as perturb_sites
from jifem.uncertainty.readout import Pieces as Pieces
from jifem.uncertainty.readout import chain_positions as chain_positions
from jifem.uncertainty.readout import make_pieces as make_pieces
from jifem.uncertainty.readout import readout as readout
from jifem.uncertainty.readout import site_lengths as site_lengths
from jifem.uncertainty.sampling import MonteCarloSetup as MonteCarloSetup
from jifem.uncertainty.sampling import draw_outputs as draw_outputs
from jifem.uncertainty.sampling import nominal_outputs as nominal_outputs
from jifem.uncertainty.sampling import outputs as outputs
from jifem.uncertainty.statistics import QUANTILE as QUANTILE
from jifem.uncertainty.statistics import SOFT_MAX_TAU as SOFT_MAX_TAU
from jifem.uncertainty.statistics import STATISTICS as STATISTICS
from jifem.uncertainty.statistics import DrawSummary as DrawSummary
from jifem.uncertainty.statistics import abs_quantile as abs_quantile
from jifem.uncertainty.statistics import folded_mean as folded_mean
from jifem.uncertainty.statistics import over_draws as over_draws
from jifem.uncertainty.statistics import rmsd as rmsd
from jifem.uncertainty.statistics import rmsd_over_moments as rmsd_over_moments
from jifem.uncertainty.statistics import soft_max as soft_max
from jifem.uncertainty.statistics import summarize_draws as summarize_draws
