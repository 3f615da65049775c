"""Monte-Carlo robustness (paper eq. 29, Tables 5-7): 1000 perturbed draws on the cantilever.

Setup (build time, not timed): the paper's 200-element forward cantilever solved for load A, the
layout C3 (6 gratings, "end" fit) or C4 (8, "distributed"), its fixed tip operator. One draw
misplaces every grating (dx ~ U[-0.05 L, 0.05 L], dtheta, dbeta ~ U[-9, 9] deg), reads the exact
forward strains at the actual sites (thin-wall shear flow), adds 3 sigma = 5 % noise and
reconstructs the tip with the nominal operator.

- ``jifem``: jifem.uncertainty.sampling.draw_outputs (random numbers + strains + G eps, vmapped
  over draws, one jit);
- ``numpy-loop``: the same maths per draw in a Python loop: numpy polynomial fields of the
  forward solution at the perturbed sites, the shear-flow strain, the noise, then one
  np.linalg.solve of the grating fit A p = eps and the tip from p (the baseline of the ratios);
- ``numpy-batched``: the same maths vectorised over the draws in numpy (no loop).

The numpy paths are fed jifem's standardised random numbers (their time excludes drawing them),
so their tips must equal jifem's: ``max_abs_diff`` checks it. Target: 1000 draws < 50 ms.

    python benchmarks/bench_robustness.py --size small
"""

from __future__ import annotations

import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402

SIZES = {
    "tiny": dict(elements=20, draws=(100,), layouts=("C3",), repeats=3, loop_cap=100),
    "small": dict(elements=200, draws=(1000,), layouts=("C3", "C4"), repeats=7, loop_cap=1000),
    "full": dict(elements=200, draws=(1000, 10_000), layouts=("C3", "C4"), repeats=7,
                 loop_cap=1000),
}
TARGET_S = 0.050  # 1000 draws


class NumpyMC:
    """Numpy version of one Monte-Carlo draw (forward fields, shear flow, noise, solve)."""

    def __init__(self, setup, perturbation, form):
        from jifem import paper  # noqa: PLC0415
        from jifem.section_fits import sensor_matrix, shear_ratios  # noqa: PLC0415

        sec, mat = paper.section(), paper.material()
        self.coeffs = np.asarray(setup.solution.field_coeffs)  # (n_members, 24, 5)
        self.offsets = np.asarray(setup.chain.offsets)
        self.members = np.asarray(setup.chain.members)
        self.s0, self.t0, self.b0 = (np.asarray(a) for a in (setup.s, setup.theta, setup.beta))
        self.length = np.asarray(setup.length)
        self.R, self.nu, self.G = float(sec.R), float(mat.nu), float(mat.G)
        self.t, self.J = float(sec.t), float(sec.J)
        self.pert = [float(v) for v in perturbation]
        m_y, m_z = shear_ratios(sec, mat)
        A = np.asarray(sensor_matrix(setup.s, setup.theta, setup.beta, form, radius=sec.R,
                                     nu=mat.nu, m_y=m_y, m_z=m_z))
        self.A = A
        self.T = np.asarray(setup.G) @ A  # tip = T p (the fit then the element solve)
        self.n = self.s0.size

    def strains(self, u, z):
        """Measured strains of draws: u (..., n, 3) U[-1, 1], z (..., n) N(0, 1)."""
        dxL, dth, dbe, n3 = self.pert[:4]
        s = self.s0 + u[..., 0] * dxL * self.length
        th = self.t0 + u[..., 1] * dth
        be = self.b0 + u[..., 2] * dbe
        k = np.clip(np.searchsorted(self.offsets, s, side="right") - 1, 0, self.members.size - 1)
        x = s - self.offsets[k]
        pw = np.stack([np.ones_like(x), x, x * x, x ** 3, x ** 4], axis=-1)  # (..., n, 5)
        f = np.einsum("...rk,...k->...r", self.coeffs[self.members[k]][..., 6:18, :], pw)
        F, e = f[..., 0:6], f[..., 6:12]
        c, sn = np.cos(be), np.sin(be)
        ct, st = np.cos(th), np.sin(th)
        R = self.R
        axial = (c * c - self.nu * sn * sn) * (e[..., 0] + R * st * e[..., 1] + R * ct * e[..., 2])
        gamma = ((F[..., 2] * ct - F[..., 1] * st) / (self.G * np.pi * (R - 0.5 * self.t) * self.t)
                 + F[..., 3] * R / (self.G * self.J))
        eps = axial + c * sn * gamma
        return eps * (1.0 + n3 / 3.0 * z)

    def loop(self, u, z):
        out = np.empty((u.shape[0], 6))
        for d in range(u.shape[0]):
            eps = self.strains(u[d], z[d])
            p = np.linalg.solve(self.A, eps)
            out[d] = self.T @ p
        return out

    def batched(self, u, z):
        eps = self.strains(u, z)  # (n_draws, n)
        p = np.linalg.solve(self.A[None], eps[..., None])[..., 0]
        return p @ self.T.T


def main(argv=None) -> int:
    args = C.parser(__doc__.splitlines()[0]).parse_args(argv)
    jax = C.setup_jax()

    from jifem import paper  # noqa: PLC0415
    from jifem.paper.reference import cantilever_reference  # noqa: PLC0415
    from jifem.studies.cantilever import cantilever_setup  # noqa: PLC0415
    from jifem.uncertainty.perturbation import Perturbation, draw as jifem_draw  # noqa: PLC0415
    from jifem.uncertainty.sampling import draw_outputs  # noqa: PLC0415

    cfg = SIZES[args.size]
    repeats = args.repeats or cfg["repeats"]
    rep = C.Reporter("robustness", args.size, args.out)
    ref = cantilever_reference(cfg["elements"], cases=("A",))
    pert = Perturbation()
    for name in cfg["layouts"]:
        form = paper.LAYOUT_FORM[name]
        setup = cantilever_setup(ref, "A", paper.layout_sites(name), form)
        npmc = NumpyMC(setup, pert, form)
        for D in cfg["draws"]:
            key = jax.random.key(0)
            comp, med, out = C.time_jax(lambda: draw_outputs(key, setup, pert, D), repeats,
                                        min_time=0.0 if args.size == "tiny" else 0.5)
            out = np.asarray(out)
            draws = jifem_draw(key, D, setup.s.shape[0], setup.s.dtype)
            u, z = np.asarray(draws.u), np.asarray(draws.z)
            n_loop = min(D, cfg["loop_cap"])
            loop_s, loop_out = C.time_numpy(lambda: npmc.loop(u[:n_loop], z[:n_loop]),
                                            1 if n_loop >= 1000 else repeats)
            loop_s_full = loop_s * D / n_loop
            bat_s, bat_out = C.time_numpy(lambda: npmc.batched(u, z), repeats)
            diff_loop = float(np.max(np.abs(loop_out - out[:n_loop])))
            diff_bat = float(np.max(np.abs(bat_out - out)))
            common = dict(case=f"cantilever {cfg['elements']} el., load A, {name} ({form})",
                          layout=name, batch=D, draws=D, repeats=repeats)
            rep.emit(impl="numpy-loop", median_s=loop_s_full, compile_s=0.0, rate=D / loop_s_full,
                     ratio=1.0, extrapolated=n_loop < D, measured_batch=n_loop,
                     max_abs_diff=diff_loop, **common)
            rep.emit(impl="numpy-batched", median_s=bat_s, compile_s=0.0, rate=D / bat_s,
                     ratio=loop_s_full / bat_s, max_abs_diff=diff_bat, **common)
            per1000 = med * 1000 / D
            rep.emit(impl="jifem", median_s=med, compile_s=comp, rate=D / med,
                     ratio=loop_s_full / med, ratio_vs_numpy_batched=bat_s / med,
                     per_1000_draws_s=per1000, target_s=TARGET_S, target_met=per1000 < TARGET_S,
                     **common)
    return 0


if __name__ == "__main__":
    sys.exit(main())
