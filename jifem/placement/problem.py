"""The placement problem: one structure, its load cases and the outputs a layout is judged by.

One type for every structure (the paper's tube is a frame of one member): the inverse frame and
the section-strain form of each member, the forward frame that makes the synthetic strains, its
load cases, the evaluation points (and dofs read there), and each member's pieces between joints.
Build it from the paper's cantilever (:func:`tube_problem`, any tube: section, material and length
are arguments), from a model file (:func:`model_problem`) or from Python objects
(:func:`frame_problem`). Every criterion of :mod:`jifem.placement.registry` and
:mod:`jifem.placement.criteria` works on it.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jifem import paper
from jifem.forward.assembly import Loads
from jifem.paper.structures import cantilever_loads
from jifem.forward.member_chain import member_chain
from jifem.forward.recovery import Chain, chain_state
from jifem.forward.solve import ForwardModel, ForwardSolution, build_model, solve_batch
from jifem.frame import Frame, line_frame, member_axes, member_properties
from jifem.io.model_forward import model_forward, model_pieces
from jifem.materials import Material
from jifem.optim.stored import stored_value
from jifem.sections import CrossSection
from jifem.sensors import PointSensors
from jifem.uncertainty.readout import Pieces, make_pieces

__all__ = ["PlacementProblem", "frame_problem", "load_shapes", "model_problem", "piece_table",
           "check_same_cases", "tube_frame", "tube_problem"]


class PlacementProblem(NamedTuple):
    """Everything about the structure a placement criterion needs (build once).

    Attributes:
      inverse: the inverse frame (the sites' members). forms, elements: per inverse member.
      points: (member, x_mm) evaluation points on the inverse frame. solve: "global" or
        "sequential".
      model: the forward model. solutions: its solutions, stacked over the distinct load
        shapes (load cases that are multiples of an earlier one share its shape: the chain is
        linear in the load, so their errors are that multiple of the shape's, draw by draw).
      load_names: names of the load cases. load_shape: (n_loads,) shape of each load case;
        load_scale: (n_loads,) its multiple of that shape.
      chain: the forward chain under the inverse frame; offsets: (n_inverse,) each inverse
        member's start along it, mm.
      reference: (n_shapes, n_points, 6) forward u, v, w (mm) and rotations (rad) at the points,
        global axes, under each shape.
      pieces: per inverse member, its pieces' boundaries (0, joints..., L), mm
        (:func:`jifem.io.model_forward.member_pieces`): the axial misplacement is a
        fraction of the piece a grating lies on.
      sensors: the fixed point sensors (displacement, rotation; a model file's
        ``[[sensors]]``, :class:`~jifem.sensors.PointSensors`) every layout of the problem
        reads beside its gratings, or None; sensor_names: their names.
    """

    inverse: Frame
    forms: tuple
    elements: tuple
    points: tuple
    solve: str
    model: ForwardModel
    solutions: ForwardSolution
    load_names: tuple
    load_shape: np.ndarray
    load_scale: np.ndarray
    chain: Chain
    offsets: np.ndarray
    reference: np.ndarray
    pieces: tuple = ()
    sensors: PointSensors | None = None
    sensor_names: tuple = ()


def load_shapes(loads) -> tuple[np.ndarray, np.ndarray, list]:
    """(shape index (n,), scale (n,), shape indices into ``loads``): load case i is
    scale[i] times the loads[shapes[shape[i]]] (to 1e-12), the first of its kind."""
    vecs = [np.concatenate([np.ravel(ld.nodal), np.ravel(ld.member_uniform)]) for ld in loads]
    shape, scale, firsts = [], [], []
    for v in vecs:
        for k, j in enumerate(firsts):
            u = vecs[j]
            c = float(v @ u) / max(float(u @ u), 1e-300)
            if np.linalg.norm(v - c * u) <= 1e-12 * max(np.linalg.norm(v), 1e-300) and c > 0:
                shape.append(k)
                scale.append(c)
                break
        else:
            shape.append(len(firsts))
            scale.append(1.0)
            firsts.append(len(shape) - 1)
    return np.asarray(shape), np.asarray(scale), firsts


def frame_problem(inverse: Frame, forms, points, forward: Frame, loads, load_names=None, *,
                  solve: str = "global", elements=None, pieces=None,
                  sensors: PointSensors | None = None, sensor_names=()) -> PlacementProblem:
    """Build a :class:`PlacementProblem` (build time: forward factorisation and solutions).

    Args:
      inverse: inverse frame. forms: one name or one per member. points: (member, x_mm) list.
      forward: the forward mesh (every inverse member must lie along a chain of its members).
      loads: list of :class:`~jifem.forward.assembly.Loads` on ``forward``.
      load_names: their names (default "load0", ...).
      solve: "global" or "sequential". elements: inverse elements (None: the forms' default).
      pieces: per inverse member, its pieces' boundaries (0, ..., L) in mm (default: each
        member one piece; a model's are :func:`jifem.io.model_forward.model_pieces`).
      sensors: fixed point sensors on the inverse frame (read by every layout), or None;
        sensor_names: their names (default "sensor0", ...).

    Raises:
      ValueError: no loads, no points, an inverse member with no forward chain along it, or
        pieces that do not run from 0 to the member's length.
    """
    if not loads:
        raise ValueError("a placement problem needs at least one load case")
    if not points:
        raise ValueError("a placement problem needs evaluation points")
    forms = (forms,) * inverse.n_members if isinstance(forms, str) else tuple(forms)
    elements = (None,) * inverse.n_members if elements is None else tuple(elements)
    model = build_model(forward)
    shape, scale, firsts = load_shapes(loads)
    distinct = [loads[j] for j in firsts]
    stacked = Loads(nodal=jnp.stack([jnp.asarray(ld.nodal) for ld in distinct]),
                    member_uniform=jnp.stack([jnp.asarray(ld.member_uniform) for ld in distinct]))
    sols = solve_batch(model, stacked)
    chain, offsets = member_chain(forward, inverse)
    pts = tuple((int(m), float(x)) for m, x in points)
    s = jnp.asarray([offsets[m] + x for m, x in pts])

    def at_points(sol):
        st = chain_state(model, sol, chain, s)
        return jnp.concatenate([st.displacement_global, st.rotation_global], axis=-1)

    ref = jax.vmap(at_points)(sols)
    names = tuple(load_names) if load_names is not None else tuple(
        f"load{i}" for i in range(len(loads)))
    L = np.asarray(member_axes(inverse, np)[0])
    pieces = (tuple((0.0, float(v)) for v in L) if pieces is None
              else tuple(tuple(float(b) for b in p) for p in pieces))
    if len(pieces) != inverse.n_members or any(
            len(p) < 2 or abs(p[0]) > 1e-9 * L[m] or abs(p[-1] - L[m]) > 1e-6 * L[m]
            or np.any(np.diff(p) <= 0) for m, p in enumerate(pieces)):
        raise ValueError("pieces: one increasing (0, ..., L) per inverse member, got "
                         f"{pieces}")
    return PlacementProblem(inverse=inverse, forms=forms, elements=elements, points=pts,
                            solve=solve, model=model, solutions=sols, load_names=names,
                            load_shape=shape, load_scale=scale, chain=chain, offsets=offsets,
                            reference=np.asarray(ref), pieces=pieces,
                            sensors=sensors if sensors is not None and sensors.n_sensors else None,
                            sensor_names=_sensor_names(sensors, sensor_names))


def _sensor_names(sensors, names) -> tuple:
    n = 0 if sensors is None else sensors.n_sensors
    names = tuple(names) if names else tuple(f"sensor{i}" for i in range(n))
    if len(names) != n:
        raise ValueError(f"sensor_names: one per point sensor ({n}), got {len(names)}")
    return names


def tube_frame(section: CrossSection | None = None, material: Material | None = None,
               length: float | None = None) -> Frame:
    """A tube as one inverse member along global X from the origin, clamped at x = 0 (default:
    the paper's cantilever, L = 660 mm, R = 13 mm, t = 1.5 mm, aluminium)."""
    section = paper.section() if section is None else section
    material = paper.material() if material is None else material
    length = paper.LENGTH if length is None else float(length)
    return line_frame(np.array([0.0, length]), section, material, supports={0: "clamped"})


@stored_value  # the forward solutions are data: a second command loads them
def tube_problem(form: str = "end", *, cases=tuple(paper.LOAD_CASES),
                 n_elements: int = paper.N_ELEMENTS, section: CrossSection | None = None,
                 material: Material | None = None, length: float | None = None,
                 loads=None, load_names=None) -> PlacementProblem:
    """A clamped tube of one inverse member with its tip as the evaluation point (build time).

    Default: the paper's cantilever (L = 660 mm, R = 13 mm, t = 1.5 mm, aluminium) under load
    cases A, B, C on a forward mesh of 200 elements.

    Args:
      form: the member's section-strain form, "end" or "distributed".
      cases: the paper's load case names (used when ``loads`` is None).
      n_elements: forward elements along the tube.
      section, material, length: another tube (mm, MPa, mm); the paper's load cases are
        forces (N), applied as :func:`jifem.paper.structures.cantilever_loads` places them.
      loads: list of :class:`~jifem.forward.assembly.Loads` on the forward mesh (``n_elements``
        equal members along global X, clamped at x = 0) instead of the paper's ``cases``;
        load_names: their names.
    """
    inverse = tube_frame(section, material, length)
    if int(n_elements) < 1:
        raise ValueError(f"n_elements must be >= 1, got {n_elements}")
    sec, mat = member_properties(inverse, 0)
    length = float(member_axes(inverse, np)[0][0])
    forward = line_frame(np.linspace(0.0, length, int(n_elements) + 1), sec, mat,
                         supports={0: "clamped"})
    if loads is None:
        loads = [cantilever_loads(forward, c) for c in cases]
        load_names = tuple(cases)
    return frame_problem(inverse, form, [(0, length)], forward, loads, load_names)


def model_problem(model, forms=None) -> PlacementProblem:
    """The :class:`PlacementProblem` of a :class:`~jifem.io.model_file.MonitorModel`
    (build time). ``forms`` (one per member) replaces the model's.

    Its ``[[sensors]]`` are the problem's fixed point sensors: every layout reads them
    beside its gratings (docs/sensor-kinds.md).

    Raises:
      ValueError: a model without ``[[loads]]`` or without ``[[points]]``, naming the file.
    """
    where = f"model file {model.source}" if model.source else "model file"
    if not model.loads:
        raise ValueError(f"{where} has no [[loads]]: placement over a frame needs its load cases "
                         "(docs/model-file.md)")
    if not model.points:
        raise ValueError(f"{where} has no [[points]]: placement over a frame needs evaluation "
                         "points for the RMSD")
    forward, loads = model_forward(model)
    forms = model.forms if forms is None else forms
    return frame_problem(model.frame, forms, model.points, forward, loads,
                         [c.name for c in model.loads], solve=model.solve,
                         elements=model.elements, pieces=model_pieces(model),
                         sensors=model.sensors, sensor_names=model.sensor_names)


def piece_table(problem: PlacementProblem) -> Pieces:
    """The inverse members' offsets along the chain and their pieces between joints, mm
    (:func:`jifem.uncertainty.readout.make_pieces` of ``problem.pieces`` and
    ``problem.offsets``): what :func:`jifem.uncertainty.readout.readout` reads the sites on."""
    return make_pieces(problem.pieces, problem.offsets)


def check_same_cases(problem: PlacementProblem, other: PlacementProblem, where: str = "model",
                     other_where: str = "baseline model") -> None:
    """Check that two problems share their load cases and evaluation points (by name and
    count; the baseline of one judged on the other's inverse frame).

    Raises:
      ValueError: naming what differs.
    """
    if tuple(problem.load_names) != tuple(other.load_names):
        raise ValueError(f"{other_where} has load cases {list(other.load_names)}, {where} has "
                         f"{list(problem.load_names)}: a baseline from another model needs the "
                         "same [[loads]]")
    if len(problem.points) != len(other.points):
        raise ValueError(f"{other_where} has {len(other.points)} [[points]], {where} has "
                         f"{len(problem.points)}: a baseline from another model needs the same "
                         "evaluation points")
    if not np.allclose(problem.reference, other.reference, rtol=1e-6, atol=1e-9):
        raise ValueError(f"{other_where} and {where} give different forward displacements at "
                         "the points: a baseline from another model needs the same structure, "
                         "loads and points")
