"""Real-time reconstruction: grating-strain samples per second through the fixed operator G.

Models: the paper's cantilever (one inverse element, layouts C3/"end" and C4/"distributed") and
the wing frame's main spar (3 inverse elements, C4 pattern on each section, 24 gratings). G is
built once (``build_operator``; its build time is reported apart). Then for a batch of B strain
samples (B, n_sites):

- ``jifem-G``: jitted ``reconstruct(op, eps)`` (one (B, n_sites) x (n_sites, n_dof) matmul);
- ``numpy-G``: the same matmul in numpy (eps @ G.T);
- ``numpy-solve``: what a solver without G does per sample, in a Python loop: per member
  np.linalg.solve (square fit) or lstsq of the grating fit A p = eps, the station strains H p,
  the element right-hand sides, assembly, and np.linalg.solve of the reduced inverse system
  K u = f. Timed on at most LOOP_CAP samples, rate extrapolated (``extrapolated: true``). It is the
  baseline of ``ratio``; its answer is checked against G (``max_rel_diff``).

Target: G at >= 1e6 samples/s on the cantilever.

    python benchmarks/bench_realtime.py --size small
"""

from __future__ import annotations

import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402

SIZES = {
    "tiny": dict(batches=(1000,), repeats=3, loop_cap=100, models=("cantilever-C4",)),
    "small": dict(batches=(1000, 10_000, 100_000, 1_000_000), repeats=7, loop_cap=10_000,
                  models=("cantilever-C3", "cantilever-C4", "wing-C4")),
    "full": dict(batches=(1000, 10_000, 100_000, 1_000_000), repeats=11, loop_cap=10_000,
                 models=("cantilever-C3", "cantilever-C4", "wing-C4")),
}
TARGET_RATE = 1e6


def build(model: str):
    """(frame, sites, forms, n_members) of a benchmark model."""
    from jifem import paper  # noqa: PLC0415
    from jifem.paper import cantilever_inverse_frame, wing_inverse_frame  # noqa: PLC0415
    from jifem.studies.wing import wing_sites  # noqa: PLC0415

    kind, layout = model.split("-")
    if kind == "cantilever":
        return cantilever_inverse_frame(), paper.layout_sites(layout), paper.LAYOUT_FORM[layout]
    inv = wing_inverse_frame()
    sites, form = wing_sites(layout, inv)
    return inv.frame, sites, form


class NumpySolve:
    """Per-sample numpy reconstruction through the fit and the inverse element system."""

    def __init__(self, frame, sites, forms):
        import jax  # noqa: PLC0415
        import jax.numpy as jnp  # noqa: PLC0415

        from jifem.frame import member_axes, member_properties  # noqa: PLC0415
        from jifem.inverse.assembly import assemble, element_system  # noqa: PLC0415
        from jifem.inverse.plan import make_plan  # noqa: PLC0415
        from jifem.section_fits import basis, sensor_matrix, shear_ratios  # noqa: PLC0415

        plan = make_plan(frame, sites, forms)
        length = np.asarray(member_axes(frame)[0])
        n_members, n_st = plan.stations.shape
        mask = plan.station_mask.astype(float)
        weights = mask * (length / mask.sum(axis=1))[:, None]
        system = element_system(frame, plan.elements, jnp.asarray(plan.stations), jnp.asarray(weights))
        K, _ = assemble(system, plan.dofs, plan.n_dof, jnp.zeros((n_members, 12, 1)))
        free = np.asarray(plan.free)
        self.K_ff = np.asarray(K)[np.ix_(free, free)]
        self.free, self.n_dof = free, plan.n_dof
        self.dofs = np.asarray(plan.dofs)
        self.s = np.asarray(system.s)  # (n_members, 12, n_st, 6)
        self.groups = [np.asarray(g) for g in plan.site_groups]
        self.A, self.H, self.square = [], [], []
        for m in range(n_members):
            sec, mat = member_properties(frame, m)
            m_y, m_z = shear_ratios(sec, mat)
            g = self.groups[m]
            form = plan.forms[m]
            A = np.asarray(sensor_matrix(jnp.asarray(sites.x)[g], jnp.asarray(sites.theta)[g],
                                         jnp.asarray(sites.beta)[g], form, radius=sec.R, nu=mat.nu,
                                         m_y=m_y, m_z=m_z))
            self.A.append(A)
            self.square.append(A.shape[0] == A.shape[1])
            self.H.append(np.asarray(basis(jnp.asarray(plan.stations[m] * length[m]), form, m_y, m_z)))

    def one(self, eps: np.ndarray) -> np.ndarray:
        R = np.zeros(self.n_dof)
        for m, g in enumerate(self.groups):
            if self.square[m]:
                p = np.linalg.solve(self.A[m], eps[g])
            else:
                p = np.linalg.lstsq(self.A[m], eps[g], rcond=None)[0]
            E = self.H[m] @ p  # (n_st, 6)
            R[self.dofs[m]] += np.einsum("ixk,xk->i", self.s[m], E)
        u = np.zeros(self.n_dof)
        u[self.free] = np.linalg.solve(self.K_ff, R[self.free])
        return u

    def loop(self, eps: np.ndarray) -> np.ndarray:
        return np.stack([self.one(e) for e in eps])


def main(argv=None) -> int:
    args = C.parser(__doc__.splitlines()[0]).parse_args(argv)
    jax = C.setup_jax()
    import time  # noqa: PLC0415

    import jax.numpy as jnp  # noqa: PLC0415

    from jifem.inverse import build_operator, reconstruct  # noqa: PLC0415

    cfg = SIZES[args.size]
    repeats = args.repeats or cfg["repeats"]
    mt = 0.0 if args.size == "tiny" else 0.3
    rep = C.Reporter("realtime", args.size, args.out)
    rng = np.random.default_rng(0)
    for model in cfg["models"]:
        frame, sites, forms = build(model)
        t0 = time.perf_counter()
        op = build_operator(frame, sites, forms)
        jax.block_until_ready(op.G)
        build_first = time.perf_counter() - t0
        t0 = time.perf_counter()
        op = build_operator(frame, sites, forms)
        jax.block_until_ready(op.G)
        build_again = time.perf_counter() - t0
        G = np.asarray(op.G)
        n_sites = G.shape[1]
        ref = NumpySolve(frame, sites, forms)
        fn = jax.jit(lambda e: reconstruct(op, e).nodes)
        eps_all = rng.standard_normal((max(cfg["batches"]), n_sites)) * 1e-4
        for B in cfg["batches"]:
            eps = eps_all[:B]
            eps_dev = jax.device_put(jnp.asarray(eps))
            n_loop = min(B, cfg["loop_cap"])
            loop_s, loop_out = C.time_numpy(lambda: ref.loop(eps[:n_loop]), 1 if n_loop >= 1000 else repeats)
            loop_rate = n_loop / loop_s
            scale = np.max(np.abs(eps[:n_loop] @ G.T))
            rel = float(np.max(np.abs(loop_out - eps[:n_loop] @ G.T)) / scale)
            common = dict(case=f"{model} ({n_sites} gratings, {G.shape[0]} dof)", model=model,
                          batch=B, n_sites=n_sites, repeats=repeats)
            rep.emit(impl="numpy-solve", median_s=B / loop_rate, compile_s=0.0, rate=loop_rate,
                     ratio=1.0, extrapolated=n_loop < B, measured_batch=n_loop,
                     max_rel_diff=rel, **common)
            np_s, _ = C.time_numpy(lambda: eps @ G.T, repeats, min_time=mt)
            rep.emit(impl="numpy-G", median_s=np_s, compile_s=0.0, rate=B / np_s,
                     ratio=(B / np_s) / loop_rate, **common)
            comp, med, out = C.time_jax(lambda: fn(eps_dev), repeats, min_time=mt)
            rate = B / med
            rep.emit(impl="jifem-G", median_s=med, compile_s=comp, rate=rate, ratio=rate / loop_rate,
                     ratio_vs_numpy_G=np_s / med, G_build_first_s=build_first,
                     G_build_s=build_again, target_rate=TARGET_RATE,
                     target_met=(rate >= TARGET_RATE) if model.startswith("cantilever") else None,
                     **common)
    return 0


if __name__ == "__main__":
    sys.exit(main())
