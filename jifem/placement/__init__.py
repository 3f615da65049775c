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

from jifem._lazy import lazy_exports as _lazy_exports

#: Every public name and where it lives; imported on first use (jifem._lazy).
_EXPORTS = {
    "CorrectedConfig": "jifem.placement.configs:CorrectedConfig",
    "EpigraphConfig": "jifem.placement.configs:EpigraphConfig",
    "PolishConfig": "jifem.placement.configs:PolishConfig",
    "RefineConfig": "jifem.placement.configs:RefineConfig",
    "SwarmConfig": "jifem.placement.configs:SwarmConfig",
    "RobustModel": "jifem.placement.criteria:RobustModel",
    "robust_model": "jifem.placement.criteria:robust_model",
    "PlacementProblem": "jifem.placement.problem:PlacementProblem",
    "frame_problem": "jifem.placement.problem:frame_problem",
    "model_problem": "jifem.placement.problem:model_problem",
    "tube_problem": "jifem.placement.problem:tube_problem",
    "CRITERIA": "jifem.placement.registry:CRITERIA",
    "Criterion": "jifem.placement.registry:Criterion",
    "Problem": "jifem.placement.registry:Problem",
    "check_sensor_count": "jifem.placement.registry:check_sensor_count",
    "evaluate_all": "jifem.placement.registry:evaluate_all",
    "make_problem": "jifem.placement.registry:make_problem",
    "problem_of": "jifem.placement.registry:problem_of",
    "PlacementResult": "jifem.placement.search:PlacementResult",
    "RobustPlacement": "jifem.placement.search:RobustPlacement",
    "place": "jifem.placement.search:place",
    "place_robust": "jifem.placement.search:place_robust",
    "LayoutSpace": "jifem.placement.space:LayoutSpace",
    "PointSpec": "jifem.placement.space:PointSpec",
    "point_specs": "jifem.placement.space:point_specs",
    "decode_sensors": "jifem.placement.space:decode_sensors",
    "bounds": "jifem.placement.space:bounds",
    "decode": "jifem.placement.space:decode",
    "layout_spaces": "jifem.placement.space:layout_spaces",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = _lazy_exports(__name__, _EXPORTS)
