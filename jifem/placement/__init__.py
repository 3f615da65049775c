"""Strain-grating placement on any tube or frame: one layout space, one problem, one family of
criteria, one staged search (the paper's tube is a frame of one member).

- :mod:`~jifem.placement.space`: the layout space over a frame's members (tilt rule or free
  angles, tilt choices, spacing, pieces between joints);
- :mod:`~jifem.placement.problem`: the placement problem (inverse frame, forms, forward frame,
  load cases, evaluation points) from the paper's tube, a model file or Python objects;
- :mod:`~jifem.placement.criteria`: the robust criteria (error statistics under the
  perturbation model, Monte Carlo or analytic) and :mod:`~jifem.placement.registry`: every
  criterion by name;
- :mod:`~jifem.placement.stages` and :mod:`~jifem.placement.search`: the search's stages and the
  two pipelines built from them; :mod:`~jifem.placement.configs`: one small settings object
  per stage; :mod:`~jifem.placement.baselines`: the layouts to beat.
"""

from jifem.placement.configs import CorrectedConfig as CorrectedConfig
from jifem.placement.configs import EpigraphConfig as EpigraphConfig
from jifem.placement.configs import PolishConfig as PolishConfig
from jifem.placement.configs import RefineConfig as RefineConfig
from jifem.placement.configs import SwarmConfig as SwarmConfig
from jifem.placement.criteria import RobustModel as RobustModel
from jifem.placement.criteria import robust_model as robust_model
from jifem.placement.problem import PlacementProblem as PlacementProblem
from jifem.placement.problem import frame_problem as frame_problem
from jifem.placement.problem import model_problem as model_problem
from jifem.placement.problem import tube_problem as tube_problem
from jifem.placement.registry import CRITERIA as CRITERIA
from jifem.placement.registry import Criterion as Criterion
from jifem.placement.registry import Problem as Problem
from jifem.placement.registry import check_sensor_count as check_sensor_count
from jifem.placement.registry import evaluate_all as evaluate_all
from jifem.placement.registry import make_problem as make_problem
from jifem.placement.registry import problem_of as problem_of
from jifem.placement.search import PlacementResult as PlacementResult
from jifem.placement.search import RobustPlacement as RobustPlacement
from jifem.placement.search import place as place
from jifem.placement.search import place_robust as place_robust
from jifem.placement.space import LayoutSpace as LayoutSpace
from jifem.placement.space import bounds as bounds
from jifem.placement.space import decode as decode
from jifem.placement.space import layout_spaces as layout_spaces
