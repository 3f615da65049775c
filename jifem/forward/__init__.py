"""Forward (reference) model: a linear-elastic 3D Timoshenko frame solver in JAX.

It makes the synthetic measurements and reference deflections that the paper took from ANSYS, on
its own element and strain recovery (independent of the inverse code path). Build once (numpy
checks, one Cholesky factorisation), then solve and recover strains under jit/vmap::

    frame = paper_cantilever()                     # jifem.paper: 200 elements
    model = build_model(frame)                     # checks + factor
    sol = solve(model, cantilever_loads(frame, "A"))
    inverse = cantilever_inverse_frame()           # jifem.paper: the frame of the sites
    eps = site_strains(model, sol, locate_sites(frame, inverse, sites))
"""

from jifem.forward.assembly import Loads as Loads
from jifem.forward.assembly import assemble_loads as assemble_loads
from jifem.forward.assembly import assemble_stiffness as assemble_stiffness
from jifem.forward.assembly import check_frame as check_frame
from jifem.forward.assembly import make_loads as make_loads
from jifem.forward.element import local_equivalent_loads as local_equivalent_loads
from jifem.forward.element import local_stiffness as local_stiffness
from jifem.forward.element import member_stiffness as member_stiffness
from jifem.forward.element import shear_parameters as shear_parameters
from jifem.forward.recovery import SHEAR_MODELS as SHEAR_MODELS
from jifem.forward.recovery import SIDES as SIDES
from jifem.forward.recovery import Chain as Chain
from jifem.forward.recovery import MemberState as MemberState
from jifem.forward.recovery import chain_locate as chain_locate
from jifem.forward.recovery import chain_sites as chain_sites
from jifem.forward.recovery import chain_state as chain_state
from jifem.forward.recovery import locate_sites as locate_sites
from jifem.forward.recovery import make_chain as make_chain
from jifem.forward.recovery import member_state as member_state
from jifem.forward.recovery import site_strains as site_strains
from jifem.forward.recovery import site_strains_on_chain as site_strains_on_chain
from jifem.forward.solve import ForwardModel as ForwardModel
from jifem.forward.solve import ForwardSolution as ForwardSolution
from jifem.forward.solve import build_model as build_model
from jifem.forward.solve import factor as factor
from jifem.forward.solve import solve as solve
from jifem.forward.solve import solve_batch as solve_batch
from jifem.forward.solve import solve_frame as solve_frame
from jifem.forward.solve import solve_vectors as solve_vectors
