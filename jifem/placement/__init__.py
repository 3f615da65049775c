"""Strain-grating placement: layout parametrisation, criteria registry, PSO + optax search."""

from jifem.placement.registry import CRITERIA as CRITERIA
from jifem.placement.registry import Criterion as Criterion
from jifem.placement.registry import Problem as Problem
from jifem.placement.registry import evaluate_all as evaluate_all
from jifem.placement.registry import check_sensor_count as check_sensor_count
from jifem.placement.registry import make_problem as make_problem
from jifem.placement.robust_criterion import RobustModel as RobustModel
from jifem.placement.robust_criterion import robust_model as robust_model
from jifem.placement.layout import LayoutSpace as LayoutSpace
from jifem.placement.layout import best_choice as best_choice
from jifem.placement.layout import bounds as bounds
from jifem.placement.layout import decode as decode
from jifem.placement.layout import layout_rows as layout_rows
from jifem.placement.layout import layout_space as layout_space
from jifem.placement.layout import make_objective as make_objective
from jifem.placement.search import PlacementResult as PlacementResult
from jifem.placement.search import place as place
