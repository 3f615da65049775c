"""The paper's Section 4 reproduced and extended, one module a study:

- :mod:`~jifem.studies.table1`: Table 1, the eigenvalue gap and conditioning of C1-C4;
- :mod:`~jifem.studies.cantilever`: the cantilever tube: the forward reference of each load case,
  noise-free reconstruction (Tables 2-4) and the Monte-Carlo robustness of a layout (Tables 5-7);
- :mod:`~jifem.studies.wing`: the wing frame, C3/C4 repeated per section, RMSD over 16 nodes
  (Tables 8-9), global vs sequential;
- :mod:`~jifem.studies.suite`: every study at once, as typed results (what ``jifem paper`` reports).

Each study is a set of pure functions over prebuilt, fixed-shape setups (NamedTuples of arrays), so
that one jit covers every draw. The Monte-Carlo machinery itself is :mod:`jifem.uncertainty`'s
(one readout builder, the sampling, the statistics over draws and the std of a sample).
"""

from jifem.studies import cantilever as cantilever
from jifem.studies import suite as suite
from jifem.studies import table1 as table1
from jifem.studies import wing as wing
from jifem.studies.cantilever import RobustnessResult as RobustnessResult
from jifem.studies.cantilever import RobustnessSummary as RobustnessSummary
from jifem.studies.cantilever import cantilever_setup as cantilever_setup
from jifem.studies.cantilever import forward_case as forward_case
from jifem.studies.cantilever import reconstruct_tip as reconstruct_tip
from jifem.studies.cantilever import robustness_case as robustness_case
from jifem.studies.cantilever import robustness_json as robustness_json
from jifem.studies.cantilever import run_robustness as run_robustness
from jifem.studies.cantilever import summarize as summarize
from jifem.studies.suite import PaperConfig as PaperConfig
from jifem.studies.suite import PaperStudies as PaperStudies
from jifem.studies.suite import paper_config as paper_config
from jifem.studies.suite import run_studies as run_studies
from jifem.studies.wing import WingResult as WingResult
from jifem.studies.wing import WingStudy as WingStudy
from jifem.studies.wing import make_wing_study as make_wing_study
from jifem.studies.wing import run_wing as run_wing
from jifem.studies.wing import wing_sites as wing_sites
