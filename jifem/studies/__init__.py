"""Studies that reproduce and extend the paper's Section 4: robustness Monte Carlo (Tables 5-7)
and the wing frame (Tables 8-9). Each study is a set of pure functions over prebuilt, fixed-shape
setups (NamedTuples of arrays), so that one jit covers every draw; :mod:`jifem.studies.suite`
runs them all.
"""

from jifem.montecarlo import MonteCarloSetup as MonteCarloSetup
from jifem.montecarlo import draw_outputs as draw_outputs
from jifem.montecarlo import measured_strains as measured_strains
from jifem.studies.cantilever import RobustnessResult as RobustnessResult
from jifem.studies.cantilever import RobustnessSummary as RobustnessSummary
from jifem.studies.cantilever import cantilever_setup as cantilever_setup
from jifem.studies.cantilever import run_robustness as run_robustness
from jifem.studies.cantilever import robustness_json as robustness_json
from jifem.studies.cantilever import summarize as summarize
from jifem.studies.wing import WingResult as WingResult
from jifem.studies.wing import WingStudy as WingStudy
from jifem.studies.wing import make_wing_study as make_wing_study
from jifem.studies.wing import rmsd as rmsd
from jifem.studies.wing import run_wing as run_wing
from jifem.studies.wing import wing_sites as wing_sites
