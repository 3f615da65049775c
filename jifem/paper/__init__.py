"""The paper (Zhao et al., Sensors 2018): its data and its structures.

:mod:`jifem.paper.constants` holds the data (geometry, material, layouts C1-C4, load cases, the
paper's tables); every public name of it is re-exported here (``paper.LENGTH``, ``paper.section()``,
``paper.LAYOUTS``). :mod:`jifem.paper.structures` builds the cantilever and wing frames, forward
meshes and inverse frames; :mod:`jifem.paper.reference` the cantilever's forward reference.
"""

from jifem.paper.constants import GRAVITY as GRAVITY
from jifem.paper.constants import K2 as K2
from jifem.paper.constants import LAYOUTS as LAYOUTS
from jifem.paper.constants import LAYOUT_FORM as LAYOUT_FORM
from jifem.paper.constants import LAYOUT_ORDER as LAYOUT_ORDER
from jifem.paper.constants import LENGTH as LENGTH
from jifem.paper.constants import LOAD_CASES as LOAD_CASES
from jifem.paper.constants import LOAD_CASE_NAMES as LOAD_CASE_NAMES
from jifem.paper.constants import N_ELEMENTS as N_ELEMENTS
from jifem.paper.constants import PAPER_GAP as PAPER_GAP
from jifem.paper.constants import PAPER_IFEM as PAPER_IFEM
from jifem.paper.constants import PAPER_TIP as PAPER_TIP
from jifem.paper.constants import PAPER_WORST as PAPER_WORST
from jifem.paper.constants import PERTURBATION as PERTURBATION
from jifem.paper.constants import POISSON as POISSON
from jifem.paper.constants import RADIUS as RADIUS
from jifem.paper.constants import SHEAR_MODULUS as SHEAR_MODULUS
from jifem.paper.constants import THICKNESS as THICKNESS
from jifem.paper.constants import WING as WING
from jifem.paper.constants import WING_DISTRIBUTED_KG as WING_DISTRIBUTED_KG
from jifem.paper.constants import WING_TIP_KG as WING_TIP_KG
from jifem.paper.constants import YOUNG as YOUNG
from jifem.paper.constants import layout_sites as layout_sites
from jifem.paper.constants import material as material
from jifem.paper.constants import section as section
from jifem.paper.reference import CantileverReference as CantileverReference
from jifem.paper.reference import cantilever_reference as cantilever_reference
from jifem.paper.structures import Wing as Wing
from jifem.paper.structures import WingInverse as WingInverse
from jifem.paper.structures import cantilever_inverse_frame as cantilever_inverse_frame
from jifem.paper.structures import cantilever_loads as cantilever_loads
from jifem.paper.structures import paper_cantilever as paper_cantilever
from jifem.paper.structures import wing_frame as wing_frame
from jifem.paper.structures import wing_inverse_frame as wing_inverse_frame
from jifem.paper.structures import wing_loads as wing_loads
