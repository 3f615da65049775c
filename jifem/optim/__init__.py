"""Optimisers: particle swarm (init/ask/tell on a pytree state, evosax style), batched
Nelder-Mead, proximal epigraph steps for max-min objectives and optax gradient refinement.

Every optimiser takes its objective the same way and its arguments in one order
(:mod:`jifem.optim.objective`).
"""

from jifem.optim.objective import as_objective as as_objective
from jifem.optim.pso import PSOParams as PSOParams
from jifem.optim.pso import PSOResult as PSOResult
from jifem.optim.pso import PSOState as PSOState
from jifem.optim.pso import pso_ask as pso_ask
from jifem.optim.pso import pso_init as pso_init
from jifem.optim.pso import pso_run as pso_run
from jifem.optim.pso import pso_run_swarms as pso_run_swarms
from jifem.optim.pso import pso_scan as pso_scan
from jifem.optim.pso import pso_step as pso_step
from jifem.optim.pso import pso_tell as pso_tell
from jifem.optim.refine import RefineResult as RefineResult
from jifem.optim.refine import RefineState as RefineState
from jifem.optim.refine import make_refiner as make_refiner
