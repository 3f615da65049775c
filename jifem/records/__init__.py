"""Records: shapes over time. A Kalman filter and RTS smoother over a strain record (state: the
section-strain parameters of the inverse frame), sequential and parallel in time; its
hyperparameters by the marginal likelihood; the uncertainty split into the random part (what
smoothing reduces) and the systematic part of the installation; metrics of a band (docs/records.md).
"""

from jifem.records.kalman import METHODS as METHODS
from jifem.records.kalman import Filtered as Filtered
from jifem.records.kalman import RecordPosterior as RecordPosterior
from jifem.records.kalman import filter_block as filter_block
from jifem.records.kalman import run_record as run_record
from jifem.records.kalman import smooth_block as smooth_block
from jifem.records.statespace import PRIORS as PRIORS
from jifem.records.statespace import Hyper as Hyper
from jifem.records.statespace import RecordModel as RecordModel
from jifem.records.statespace import StateSpace as StateSpace
from jifem.records.statespace import noise_variances as noise_variances
from jifem.records.statespace import record_model as record_model
from jifem.records.statespace import Patterns as Patterns
from jifem.records.statespace import record_patterns as record_patterns
from jifem.records.statespace import full_patterns as full_patterns
from jifem.records.statespace import state_space as state_space
from jifem.records.hyper import fit_hyper as fit_hyper
from jifem.records.hyper import log_likelihood as log_likelihood
from jifem.records.metrics import coverage as coverage
from jifem.records.metrics import crps_gaussian as crps_gaussian
from jifem.records.metrics import nrmse as nrmse
from jifem.records.metrics import rmse as rmse
from jifem.records.split import FIT_SAMPLES as FIT_SAMPLES
from jifem.records.split import RecordShape as RecordShape
from jifem.records.split import per_sample_shape as per_sample_shape
from jifem.records.split import record_shape as record_shape
from jifem.records.split import systematic_std as systematic_std
from jifem.records.split import systematic_scale as systematic_scale
