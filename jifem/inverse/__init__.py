"""Inverse frame elements, assembly and the real-time strain-to-shape operator G
(docs/reference.md section 6).

The model and strain files of `jifem sense` are :mod:`jifem.io`'s; the paper's inverse frames
:mod:`jifem.paper`'s.
"""

from jifem.inverse.elements import DEFAULT_STATIONS as DEFAULT_STATIONS
from jifem.inverse.elements import MIN_STATIONS as MIN_STATIONS
from jifem.inverse.elements import ElementMatrices as ElementMatrices
from jifem.inverse.elements import default_stations as default_stations
from jifem.inverse.elements import element_matrices as element_matrices
from jifem.inverse.elements import shape_rows as shape_rows
from jifem.inverse.elements import strain_weights as strain_weights
from jifem.inverse.plan import SOLVES as SOLVES
from jifem.inverse.plan import SOURCES as SOURCES
from jifem.inverse.plan import default_element as default_element
from jifem.inverse.plan import InverseOperator as InverseOperator
from jifem.inverse.plan import InversePlan as InversePlan
from jifem.inverse.operator import Reconstruction as Reconstruction
from jifem.inverse.cantilever import TipOperator as TipOperator
from jifem.inverse.operator import build_operator as build_operator
from jifem.inverse.cantilever import cantilever_tip_operator as cantilever_tip_operator
from jifem.inverse.plan import check_operator as check_operator
from jifem.inverse.plan import make_plan as make_plan
from jifem.inverse.operator import inverse_operator as inverse_operator
from jifem.inverse.operator import reconstruct as reconstruct
from jifem.inverse.stations import solve_station_strains as solve_station_strains
from jifem.inverse.stations import station_operator as station_operator
from jifem.inverse.observability import Observability as Observability
from jifem.inverse.observability import check_observable as check_observable
