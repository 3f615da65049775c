"""Optimisers: particle swarm (pure steps on a pytree state) and optax gradient refinement."""

from jifem.optim.pso import PSOParams as PSOParams
from jifem.optim.pso import PSOResult as PSOResult
from jifem.optim.pso import PSOState as PSOState
from jifem.optim.pso import pso_init as pso_init
from jifem.optim.pso import pso_run as pso_run
from jifem.optim.pso import pso_run_swarms as pso_run_swarms
from jifem.optim.pso import pso_scan as pso_scan
from jifem.optim.pso import pso_step as pso_step
from jifem.optim.refine import RefineResult as RefineResult
from jifem.optim.refine import RefineState as RefineState
from jifem.optim.refine import make_refiner as make_refiner
