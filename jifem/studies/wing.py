"""The wing frame (paper Section 4.2, Tables 8-9; docs/reference.md section 7), on our own
simulated frame.

The paper's frame had thin plates besides its two spars and is stiffer than the bare two-tube
frame simulated here (:func:`jifem.paper.wing_frame`: main spar R = 13, rear spar R = 11.5,
t = 1.5, 2 m, ribs at the three section boundaries); its test data are not available. So our
deflections are larger than Table 8's and the numbers compare iFEM with OUR forward model, not
with the paper's NDI measurements.

Gratings: on the main spar only, in each of the three sections the C4 pattern (8 gratings,
x as fractions of the section's length, "distributed" fit) or the C3 pattern (6, "end" fit).
Reconstruction: global (all sections at once) or sequential (section by section from the root,
as the paper did). Error: RMSD over 16 nodes (paper eq. 31,
:func:`jifem.uncertainty.statistics.rmsd`) of u, v, w along the main spar.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jifem import paper
from jifem._typing import Array
from jifem.forward.member_chain import member_chain
from jifem.forward.recovery import Chain, chain_state
from jifem.forward.solve import ForwardModel, build_model, solve
from jifem.frame import Frame, member_axes
from jifem.inverse import SOLVES, build_operator
from jifem.paper.structures import Wing, WingInverse, wing_frame, wing_inverse_frame, wing_loads
from jifem.sensors import Sites, make_sites
from jifem.uncertainty import perturbation as pert
from jifem.uncertainty.readout import make_pieces, readout
from jifem.uncertainty.sampling import MonteCarloSetup, draw_outputs, nominal_outputs
from jifem.uncertainty.statistics import over_draws, rmsd

__all__ = ["ROMAN", "LOAD_STEPS", "PAPER_RMSD", "PAPER_MAX_V", "section_sites", "wing_sites",
           "WingStudy", "make_wing_study", "wing_setup", "WingResult", "run_wing", "wing_json"]

#: Load steps of Table 8: (kind, label, kg).
ROMAN = ("i", "ii", "iii", "iv", "v", "vi")
LOAD_STEPS = tuple(("tip", ROMAN[k], kg) for k, kg in enumerate(paper.WING_TIP_KG)) + tuple(
    ("distributed", ROMAN[k], kg) for k, kg in enumerate(paper.WING_DISTRIBUTED_KG))
#: The paper's Table 9 RMSD (mm), [layout][dof] -> 11 values (tip i-vi, distributed i-v), against
#: NDI measurements of the paper's (stiffer, plated) frame.
PAPER_RMSD = {
    "C3": {"u": (0.068, 0.097, 0.151, 0.205, 0.277, 0.296, 0.018, 0.037, 0.062, 0.079, 0.102),
           "v": (0.166, 0.176, 0.292, 0.518, 0.381, 0.416, 0.132, 0.169, 0.230, 0.261, 0.308),
           "w": (0.049, 0.055, 0.056, 0.169, 0.142, 0.115, 0.061, 0.131, 0.107, 0.119, 0.155)},
    "C4": {"u": (0.069, 0.098, 0.152, 0.207, 0.280, 0.298, 0.018, 0.038, 0.062, 0.080, 0.103),
           "v": (0.196, 0.246, 0.357, 0.541, 0.641, 0.644, 0.134, 0.174, 0.236, 0.269, 0.320),
           "w": (0.09, 0.09, 0.164, 0.317, 0.208, 0.234, 0.070, 0.156, 0.146, 0.169, 0.219)},
}
#: The paper's Table 8 maximum displacements v (mm): NDI, then iFEM C3, C4 (11 load steps).
PAPER_MAX_V = {
    "NDI": (3.8, 6.1, 9.5, 13.2, 16.1, 18.1, 0.9, 2.5, 3.9, 5.0, 6.4),
    "C3": (3.7, 5.7, 9.2, 13.9, 17.4, 19.2, 1.0, 2.7, 4.1, 5.2, 6.7),
    "C4": (4.0, 6.4, 9.9, 12.6, 15.3, 17.1, 0.8, 2.2, 3.6, 4.7, 6.0),
}


def section_sites(pattern: str, frame: Frame) -> tuple[Sites, str]:
    """A Table 1 pattern repeated on every member of a frame (x as fractions of each member).

    Args:
      pattern: a Table 1 layout name ("C3": 6 per member, "end" form; "C4": 8, "distributed").
      frame: the inverse frame, one member per section (e.g. a spar's sections).

    Returns:
      (sites, form): sites on the frame's members (x from each member's start, mm; angles rad),
      member by member; the form of the pattern.

    Raises:
      ValueError: on an unknown pattern.
    """
    if pattern not in paper.LAYOUTS:
        raise ValueError(f"unknown pattern {pattern!r}; choose from {sorted(paper.LAYOUTS)}")
    rows = np.asarray(paper.LAYOUTS[pattern], float)  # (m, 3) x/L, deg, deg
    lengths = np.asarray(member_axes(frame)[0])
    n_sec = lengths.size
    x = np.concatenate([rows[:, 0] * lengths[k] for k in range(n_sec)])
    th = np.tile(np.deg2rad(rows[:, 1]), n_sec)
    be = np.tile(np.deg2rad(rows[:, 2]), n_sec)
    member = np.repeat(np.arange(n_sec), rows.shape[0])
    return make_sites(x, th, be, member), paper.LAYOUT_FORM[pattern]


def wing_sites(pattern: str, inverse: WingInverse) -> tuple[Sites, str]:
    """The gratings of a Table 1 pattern repeated on every section of the wing's main spar
    (:func:`section_sites` on ``inverse.frame``, from :func:`jifem.paper.wing_inverse_frame`)."""
    return section_sites(pattern, inverse.frame)


class WingStudy(NamedTuple):
    """Everything built once for the wing study.

    Attributes:
      wing: the forward frame and its bookkeeping.
      model: its factored forward model.
      chain: the main spar as one chain (positions from the root, mm).
      inverse: the inverse frame (one member per section) and the 16 evaluation positions.
      sites: layout name -> (sites on the inverse frame, form).
      operators: (layout, solve) -> :class:`~jifem.inverse.InverseOperator` with the
        evaluation points.
    """

    wing: Wing
    model: ForwardModel
    chain: Chain
    inverse: WingInverse
    sites: dict
    operators: dict


def _eval_points(inverse: WingInverse) -> list[tuple[int, float]]:
    b = np.asarray(inverse.frame.nodes)[:, 0]
    out = []
    for x in np.asarray(inverse.eval_x, float):
        m = int(np.clip(np.searchsorted(b, x, side="left") - 1, 0, b.size - 2))
        out.append((m, float(x - b[m])))
    return out


def make_wing_study(layouts=("C3", "C4"), elements_per_section: int = 20, chord: float = 200.0,
                    n_eval: int = 16) -> WingStudy:
    """Build the forward wing, the inverse main spar, the layouts and their operators (build time).

    Args:
      layouts: Table 1 patterns repeated per section ("C3", "C4").
      elements_per_section: forward spar elements per section.
      chord: spar separation, mm.
      n_eval: RMSD nodes along the main spar (paper: 16).
    """
    wing = wing_frame(chord=chord, elements_per_section=elements_per_section)
    model = build_model(wing.frame)
    inverse = wing_inverse_frame(n_eval=n_eval)
    chain, _ = member_chain(wing.frame, inverse.frame)  # the main spar, root to tip
    points = _eval_points(inverse)
    sites, ops = {}, {}
    for name in layouts:
        s, form = wing_sites(name, inverse)
        sites[name] = (s, form)
        for how in SOLVES:
            ops[name, how] = build_operator(inverse.frame, s, form, points=points, solve=how)
    return WingStudy(wing=wing, model=model, chain=chain, inverse=inverse, sites=sites,
                     operators=ops)


def wing_setup(study: WingStudy, solution, name: str, reference: Array,
               solves=SOLVES) -> MonteCarloSetup:
    """Monte-Carlo setup of one layout under one load: the outputs are u, v, w at the nodes for
    each solve in ``solves``, stacked (so one draw feeds every solve the same strains). Each
    section is one piece, starting along the spar at its start node's x
    (:func:`jifem.uncertainty.readout.readout`).

    Args:
      study: from :func:`make_wing_study`.
      solution: forward solution of the load step.
      name: layout name.
      reference: (n_eval, 3) forward u, v, w at the nodes, mm.
      solves: solve names, in output order.

    Returns:
      :class:`~jifem.uncertainty.sampling.MonteCarloSetup` with n_out = len(solves) * n_eval * 3.
    """
    sites, _ = study.sites[name]
    frame = study.inverse.frame
    lengths = np.asarray(member_axes(frame)[0])
    start = np.asarray(frame.nodes)[np.asarray(frame.members)[:, 0], 0]  # (n_sections,) mm
    pieces = make_pieces([(0.0, L) for L in lengths], start)
    G = jnp.concatenate([study.operators[name, how].G_points[:, :3, :].reshape(-1, sites.n_sites)
                         for how in solves])  # (n_solves * n_eval * 3, n_sites)
    ref = jnp.tile(jnp.asarray(reference).reshape(-1), len(solves))
    return readout(study.model, solution, study.chain, sites, pieces, G, ref)


class WingResult(NamedTuple):
    """Wing study results (numpy).

    Attributes:
      steps: the load steps, ((kind, label, kg), ...).
      eval_x: (n_eval,) RMSD node positions, mm.
      reference: (n_steps, n_eval, 3) forward u, v, w at the nodes, mm.
      reconstructed: {(layout, solve): (n_steps, n_eval, 3)} noise-free iFEM u, v, w, mm.
      rmsd: {(layout, solve): (n_steps, 3)} noise-free RMSD of u, v, w, mm.
      rmsd_noisy: {(layout, solve): (n_steps, 3)} mean RMSD over the noisy draws, mm (or empty).
      max_reference, max_reconstructed: signed value of largest magnitude over the nodes, per
        step and dof: (n_steps, 3) and {(layout, solve): (n_steps, 3)}, mm.
      n_draws: draws per noisy estimate (0: none).
    """

    steps: tuple
    eval_x: np.ndarray
    reference: np.ndarray
    reconstructed: dict
    rmsd: dict
    rmsd_noisy: dict
    max_reference: np.ndarray
    max_reconstructed: dict
    n_draws: int


def _signed_max(a: np.ndarray) -> np.ndarray:
    """Value of largest magnitude along the node axis (-2)."""
    idx = np.argmax(np.abs(a), axis=-2)
    return np.take_along_axis(a, idx[..., None, :], axis=-2)[..., 0, :]


def run_wing(study: WingStudy, key=None, n_draws: int = 0, perturbation=None,
             steps=LOAD_STEPS) -> WingResult:
    """RMSD of u, v, w over the nodes for every load step, layout and solve (paper Table 9).

    Args:
      study: from :func:`make_wing_study`.
      key: PRNG key of the noisy draws (the same for every step, layout and solve: common
        random numbers); needed when ``n_draws > 0``.
      n_draws: noisy draws per (step, layout, solve); 0 for noise-free only.
      perturbation: default the paper's eq. 29 model (section lengths for dx).
      steps: load steps ((kind, label, kg), ...).

    Returns:
      :class:`WingResult`.
    """
    if n_draws > 0 and key is None:
        raise ValueError("run_wing: a PRNG key is needed for noisy draws")
    perturbation = pert.Perturbation() if perturbation is None else perturbation
    x_eval = jnp.asarray(study.inverse.eval_x)
    refs, recon, err, noisy = [], {}, {}, {}
    for kind, _, kg in steps:
        sol = solve(study.model, wing_loads(study.wing, kind, kg))
        ref = chain_state(study.model, sol, study.chain, x_eval).displacement_global  # (n_eval, 3)
        refs.append(np.asarray(ref))
        for name in study.sites:
            solves = tuple(h for h in SOLVES if (name, h) in study.operators)
            setup = wing_setup(study, sol, name, ref, solves)
            r = np.asarray(nominal_outputs(setup)).reshape(len(solves), -1, 3)
            out = None
            if n_draws > 0:  # (n_draws, n_solves, n_eval, 3)
                out = draw_outputs(key, setup, perturbation, int(n_draws)).reshape(
                    n_draws, len(solves), -1, 3)
            for j, how in enumerate(solves):
                recon.setdefault((name, how), []).append(r[j])
                err.setdefault((name, how), []).append(np.asarray(rmsd(r[j], ref)))
                if out is not None:
                    noisy.setdefault((name, how), []).append(
                        np.asarray(over_draws(rmsd(out[:, j], ref), "mean", axis=0)))
    stack = lambda d: {k: np.stack(v) for k, v in d.items()}  # noqa: E731
    reference = np.stack(refs)
    reconstructed = stack(recon)
    return WingResult(steps=tuple(steps), eval_x=np.asarray(x_eval), reference=reference,
                      reconstructed=reconstructed, rmsd=stack(err), rmsd_noisy=stack(noisy),
                      max_reference=_signed_max(reference),
                      max_reconstructed={k: _signed_max(v) for k, v in reconstructed.items()},
                      n_draws=int(n_draws))


def wing_json(result: WingResult) -> dict:
    """A JSON-able summary of :class:`WingResult` (steps, RMSD, max displacements)."""
    def per_step(arr):
        return {f"{kind}-{label}": dict(zip("uvw", map(float, row)))
                for (kind, label, _), row in zip(result.steps, arr)}

    return {
        "steps": [{"kind": k, "label": lab, "kg": kg} for k, lab, kg in result.steps],
        "eval_x_mm": result.eval_x.tolist(),
        "n_draws": result.n_draws,
        "rmsd": {f"{n}/{h}": per_step(v) for (n, h), v in result.rmsd.items()},
        "rmsd_noisy": {f"{n}/{h}": per_step(v) for (n, h), v in result.rmsd_noisy.items()},
        "max_reference": per_step(result.max_reference),
        "max_reconstructed": {f"{n}/{h}": per_step(v)
                              for (n, h), v in result.max_reconstructed.items()},
    }
