"""Records (issue 28): calibration, accuracy and speed of the smoother over strain records.

    python benchmarks/study_records.py --size small [--parts calibration,accuracy,speed]

On the paper's cantilever (layout C4, distributed form; load case A scaled by a load history),
or with ``--structure wing`` the wing's main spar with its 24 gratings
(``examples/wing-frame/model-spar.toml``, ``layout-24-spar.json``; distributed form, or the model
file's end form with ``--wing-form end``; the model file's
largest load step scaled by the load history; strains and truth from the forward frame). The
prior of the calibration and speed parts is ``--prior`` (default ``jifem.names.DEFAULT_PRIOR``,
irw); the accuracy part runs rw and irw:

- calibration: over simulated installations (misplacement drawn once per record, noise per
  sample, the paper's perturbation model), the fraction of samples whose 95 % band covers the
  true tip v and w, for per-sample iFEM (the ``sense --uncertainty`` std) and for the smoother
  (random and systematic parts combined), with the band's model part (the systematic part
  times kappa, :func:`jifem.records.systematic_scale`, from 1,000 installations of the forward
  model drawn on other keys) and without it (``*_first_order``). Target 93-97 %.
- accuracy: the RMS error of the random part (nominal installation: no misplacement) of the
  smoother vs per-sample iFEM on a record sampled 50x faster than its load changes
  (a(t) = 1 + 0.5 sin(t / 50)), and on a step (a = 1, then 2 at the middle), with the error in
  the 20 samples after the step.
- speed: samples/s of the parallel and sequential smoother (blocks of 4096) and of a numpy
  Kalman filter + RTS smoother of the same model written here (one Python loop per sample).
- agreement: the parallel smoother and filter against the sequential ones over records of
  ``--lengths`` samples (blocks of 4096): the largest difference of an output's mean over its
  largest value and over its posterior std, of its variance, and of the log-likelihood.

Sizes: tiny (smoke), small (20 installations x 1,000 samples; 100,000 samples for speed),
full (the issue's 200 x 2,000; 1,000,000 samples); ``--installs``, ``--samples`` and
``--speed-samples`` override them. ``--figures DIR`` saves records_slow.png (a record: the true
tip, per-sample iFEM, the smoothed shape and its band) and records_step.png (the step's
transient); records_wing_slow.png and records_wing_step.png for the wing. The numpy baseline smooths at most ``--numpy-samples`` (default 100,000).
"""

from __future__ import annotations

import sys
import time

import _common

from jifem import names

SIZES = {"tiny": dict(installs=2, T=200, speed_T=2000, fit=100),
         "small": dict(installs=20, T=1000, speed_T=100_000, fit=150),
         "full": dict(installs=200, T=2000, speed_T=1_000_000, fit=150)}


#: The wing's member form (``--wing-form``): the end form's nominal tip error is 4.1 % (_wing).
WING_FORM = "distributed"

#: Samples per block of the studies' smoother and fit: the parallel scan's compile grows with
#: the levels of its blocks (a fit over blocks of 2,000 took 4 minutes to compile at load 15).
BLOCK = 128


def _cantilever():
    """The paper's cantilever, layout C4, distributed form, load case A (8 gratings)."""
    import jax
    import jax.numpy as jnp

    from jifem import paper
    from jifem.inverse import build_operator, make_plan
    from jifem.paper.reference import cantilever_reference
    from jifem.paper.structures import cantilever_inverse_frame
    from jifem.inverse.patterns import pattern_basis
    from jifem.records import record_model
    from jifem.studies.cantilever import layout_strains
    from jifem.uncertainty import half_widths, paper_perturbation, strain_jacobian_map
    from jifem.uncertainty import perturbation as pert_mod
    frame, sites = cantilever_inverse_frame(), paper.layout_sites("C4")
    op = build_operator(frame, sites, "distributed")
    plan = make_plan(frame, sites, "distributed")
    pert = paper_perturbation()
    model = record_model(pattern_basis(plan, frame, sites, op.G), pert.noise_3sigma)
    K = strain_jacobian_map(plan, frame, sites.x, sites.theta, sites.beta)
    widths = half_widths(pert, jnp.full(8, paper.LENGTH), 8)
    ref = cantilever_reference(cases=("A",))

    def installed(key, misplaced=True):
        """(8,) noise-free strains of one installation at load 1, mm/mm."""
        act = sites
        if misplaced:
            d = pert_mod.draw_one(key, 8)
            d = pert_mod.Draws(**{f: getattr(d, f)[None] for f in d._fields})
            a = pert_mod.perturb_sites(sites, d, pert, paper.LENGTH)
            act = type(a)(x=a.x[0], theta=a.theta[0], beta=a.beta[0], member=a.member[0])
        return layout_strains(ref, "A", act)

    return dict(name="cantilever", form="distributed", G=op.G, model=model, K=K, widths=widths, pert=pert,
                installed=installed, tip_ref=jnp.asarray(ref.tip["A"])[1:3], tip=7,
                label="cantilever C4, load A")


def _wing(model=None, form=WING_FORM):
    """The wing's main spar with its 24 gratings (examples/wing-frame/model-spar.toml,
    layout-24-spar.json; or ``model``, a parsed model file of the wing) in the member form
    ``form`` (None: the model file's, ``end``), its largest load step of the model file; the
    truth and the strains are the forward frame's (thin-wall shear flow at the misplaced sites).

    The spar is one inverse member over the two rib joints, whose forces kink its bending
    moment: the end form (a linear moment) reads the nominal tip v 4.1 % too large, the
    distributed form (quadratic) 0.04 % (docs/records.md), so the study's default is
    ``distributed`` (24 gratings for its 8 parameters)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jifem.io.model_file import model_operator
    from jifem.io.record_io import model_error_setup
    from jifem.placement.criteria import robust_model
    from jifem.inverse.patterns import pattern_basis
    from jifem.placement.problem import model_problem
    from jifem.records import record_model
    from jifem.uncertainty import perturbation as pert_mod
    from jifem.uncertainty import sampling as mc
    from jifem.uncertainty.readout import readout
    model = _common.wing_spar_24() if model is None else model
    if form is not None:
        model = model._replace(forms=(form,) * len(model.forms))
    n = len(model.names)
    pert = pert_mod.paper_perturbation()
    fm = robust_model(model_problem(model), np.asarray(model.sites.member), jax.random.key(0),
                      estimator="montecarlo", n_draws=2)
    op = model_operator(model)
    G = jnp.concatenate([op.G, op.G_points.reshape(-1, n)])
    Gp = np.asarray(op.G_points)[:, :3, :].reshape(-1, n)
    c = int(np.argmax(np.abs(np.asarray(fm.load_scale))))
    shape, scale = int(np.asarray(fm.load_shape)[c]), float(fm.load_scale[c])
    sol = jax.tree_util.tree_map(lambda a: a[shape], fm.solutions)
    setup = readout(fm.model, sol, fm.chain, model.sites, fm.pieces, Gp, fm.reference[shape])
    quiet = pert._replace(noise_3sigma=0.0)  # the noise is drawn per sample, below
    exact = jax.jit(lambda d: mc.measured_strains(d, setup, quiet)[0] * scale)
    plan, K, widths = model_error_setup(model, pert)
    rm = record_model(pattern_basis(plan, model.frame, model.sites, G), pert.noise_3sigma)

    def installed(key, misplaced=True):
        """(24,) noise-free strains of one installation at load 1 (the load step), mm/mm."""
        d = pert_mod.draw_one(key, n)
        d = pert_mod.Draws(**{f: getattr(d, f)[None] for f in d._fields})
        if not misplaced:
            d = d._replace(u=jnp.zeros_like(d.u))
        return exact(d)

    # the last point (p16) is the spar's tip (x = 2000 mm): its v is this row of G
    tip = int(op.G.shape[0] + (op.G_points.shape[0] - 1) * op.G_points.shape[1] + 1)
    return dict(name="wing", form=model.forms[0], G=G, model=rm, K=K, widths=widths, pert=pert, installed=installed,
                tip_ref=jnp.asarray(fm.reference[shape])[-1, 1:3] * scale, tip=tip,
                label=f"wing spar, 24 gratings, {model.forms[0]} form, load step {c + 1}")


SETUPS = {"cantilever": _cantilever, "wing": _wing}


def _strains(s, key, load, misplaced=True):
    """(T, n_sites) readings of one installation under the load history ``load`` (T,):
    misplacement drawn once, noise 3 sigma = 5 % of the value per sample."""
    import jax
    k1, k2 = jax.random.split(key)
    eps = s["installed"](k1, misplaced)
    z = jax.random.normal(k2, (load.shape[0], eps.shape[0]))
    return load[:, None] * eps[None, :] * (1.0 + s["pert"].noise_3sigma / 3.0 * z)


#: Installations of the forward model drawn at the design stage for the band's model part
#: (:func:`jifem.records.systematic_scale`), on keys apart from the calibration's.
N_DESIGN = 1000


def design_scale(s, key, n=N_DESIGN):
    """(n_out,) the systematic part's factor kappa from ``n`` drawn installations of the forward
    model (noise-free, load 1): 1 except the tip's v and w (the outputs whose truth the study
    has)."""
    import jax
    import jax.numpy as jnp

    from jifem.records import systematic_scale
    j = s["tip"]
    eps = jnp.stack([s["installed"](k) for k in jax.random.split(key, n)])
    err = eps @ s["G"][j:j + 2].T - s["tip_ref"][None, :]
    kappa = systematic_scale(s["G"][j:j + 2], s["K"], eps, err, s["widths"], s["pert"])
    return jnp.ones(s["G"].shape[0]).at[j:j + 2].set(kappa)


def calibration(s, size, key, installs=None, T=None, prior=None, method="parallel"):
    """Coverage of the 95 % band over installations; the bands with the model part (the
    systematic part times :func:`design_scale`'s kappa, tags ``ifem``, ``smooth``) and the
    first-order ones (kappa = 1: ``ifem_first_order``, ``smooth_first_order``)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jifem.records import coverage, crps_gaussian, fit_hyper, per_sample_shape, record_shape
    T = T or SIZES[size]["T"]
    t = jnp.arange(T)
    load = 1.0 + 0.5 * jnp.sin(2 * jnp.pi * t / T)  # quasi-static: one cycle per record
    truth = load[:, None] * s["tip_ref"][None, :]  # tip v, w
    prior = prior or names.DEFAULT_PRIOR
    j = s["tip"]
    keys = jax.random.split(key, installs or SIZES[size]["installs"])
    nominal = s["G"][j:j + 2] @ s["installed"](keys[0], misplaced=False) - s["tip_ref"]
    kappa = design_scale(s, jax.random.fold_in(key, 10_000))
    y0 = _strains(s, keys[0], load)
    hyper, _ = fit_hyper(s["model"], y0, prior, steps=SIZES[size]["fit"], block=BLOCK)
    tags = ("ifem", "smooth", "ifem_first_order", "smooth_first_order")
    cov = {tag: [] for tag in tags}
    crps = {tag: [] for tag in tags}
    parts = {tag: [] for tag in tags}
    t0 = time.perf_counter()
    for i, k in enumerate(keys):
        if i and i % 10 == 0:
            print(f"calibration: {i}/{len(keys)} installations, {time.perf_counter() - t0:.0f} s",
                  file=sys.stderr, flush=True)
        y = _strains(s, k, load)
        for tag, sh in (("ifem", per_sample_shape(s["G"], s["K"], y, s["widths"], s["pert"],
                                                  scale=kappa)),
                        ("smooth", record_shape(s["model"], s["G"], s["K"], y, s["widths"],
                                                s["pert"], hyper=hyper, prior=prior,
                                                method=method, block=BLOCK, scale=kappa))):
            m = sh.mean[:, j:j + 2]
            rnd, sysd = sh.random_std[:, j:j + 2], sh.systematic_std[:, j:j + 2]
            for tg, sd in ((tag, sh.std[:, j:j + 2]),  # the first-order band: kappa = 1
                           (tag + "_first_order",
                            jnp.sqrt(rnd ** 2 + (sysd / kappa[j:j + 2]) ** 2))):
                cov[tg].append(np.asarray(coverage(m, sd, truth, axis=0)))
                crps[tg].append(np.asarray(crps_gaussian(m, sd, truth, axis=0)))
                parts[tg].append([float(jnp.median(rnd[:, 0])),
                                  float(jnp.median(sd[:, 0] ** 2 - rnd[:, 0] ** 2) ** 0.5)])
    out = {}
    for tag in cov:
        per = np.stack(cov[tag])  # (installations, 2): each one's share of covered samples
        c = np.mean(per, axis=0)
        se = np.std(per, axis=0, ddof=1) / np.sqrt(per.shape[0])  # over installations
        out[tag] = {"coverage_v": float(c[0]), "coverage_w": float(c[1]),
                    "coverage_se_v": float(se[0]), "coverage_se_w": float(se[1]),
                    "crps_v_mm": float(np.mean(np.stack(crps[tag])[:, 0])),
                    "crps_w_mm": float(np.mean(np.stack(crps[tag])[:, 1])),
                    "median_random_std_v_mm": float(np.mean(np.asarray(parts[tag])[:, 0])),
                    "median_systematic_std_v_mm": float(np.mean(np.asarray(parts[tag])[:, 1]))}
    return {"part": "calibration", "structure": s["name"], "prior": prior, "method": method,
            "installations": len(keys), "samples": T, "form": s.get("form"),
            "nominal_ifem_error_v_mm": float(nominal[0]),
            "nominal_ifem_error_w_mm": float(nominal[1]),
            "design_draws": N_DESIGN, "kappa_v": float(kappa[j]), "kappa_w": float(kappa[j + 1]),
            "q": float(jnp.exp(hyper.log_q)), **out}


def _figure(path, t, truth, ifem, sm, title, j=7):
    """Tip v of a record: truth, per-sample iFEM, the smoother's mean and its 95 % band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.plot(t, ifem.mean[:, j], ".", ms=2, color="0.6", label="per-sample iFEM")
    m, sd = np.asarray(sm.mean[:, j]), np.asarray(sm.random_std[:, j])
    ax.fill_between(t, m - 1.96 * sd, m + 1.96 * sd, color="C0", alpha=0.3,
                    label="smoother, 95 % band (random part)")
    ax.plot(t, m, color="C0", lw=1.2, label="smoother")
    ax.plot(t, truth[:, 0], "k--", lw=1, label="true tip v")
    ax.set_xlabel("sample")
    ax.set_ylabel("tip v (mm)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def accuracy(s, size, key, T=None, figures=None):
    import jax.numpy as jnp
    import numpy as np

    from jifem.records import per_sample_shape, record_shape, rmse
    T = max(T or SIZES[size]["T"], 400)
    t = jnp.arange(T)
    rows = []
    for name, load in (("slow (50x)", 1.0 + 0.5 * jnp.sin(t / 50.0)),
                       ("step", jnp.where(t < T // 2, 1.0, 2.0))):
        y = _strains(s, key, load, misplaced=False)
        truth = load[:, None] * s["tip_ref"][None, :]
        ifem = per_sample_shape(s["G"], s["K"], y, s["widths"], s["pert"])
        row = {"part": "accuracy", "structure": s["name"], "record": name, "samples": T}
        i = s["tip"]
        for prior in ("rw", "irw"):
            sm = record_shape(s["model"], s["G"], s["K"], y, s["widths"], s["pert"],
                              prior=prior, block=1024)
            for j, dof in ((0, "v"), (1, "w")):
                ei = float(rmse(ifem.mean[:, i + j], truth[:, j]))
                es = float(rmse(sm.mean[:, i + j], truth[:, j]))
                row[f"{prior}_ratio_{dof}"] = ei / es
                row[f"ifem_rmse_{dof}_mm"] = ei
                row[f"{prior}_rmse_{dof}_mm"] = es
            if name == "step":
                w = slice(T // 2, T // 2 + 20)
                row[f"{prior}_transient_rmse_v_mm"] = float(rmse(sm.mean[w, i], truth[w, 0]))
                row["ifem_transient_rmse_v_mm"] = float(rmse(ifem.mean[w, i], truth[w, 0]))
            row[f"{prior}_q"] = float(np.exp(sm.hyper.log_q))
            best = sm if prior == "irw" else None
        if figures:
            import os
            tag = ("" if s["name"] == "cantilever" else s["name"] + "_") + (
                "slow" if name.startswith("slow") else "step")
            w = slice(None) if tag == "slow" else slice(T // 2 - 60, T // 2 + 140)
            tt = np.arange(T)[w]
            sub = type(best)(*[a[w] if hasattr(a, "shape") and a.ndim == 2 else a
                               for a in best])
            isub = type(ifem)(*[a[w] if hasattr(a, "shape") and a.ndim == 2 else a
                                for a in ifem])
            row["figure"] = _figure(os.path.join(figures, f"records_{tag}.png"), tt,
                                    np.asarray(truth)[w], isub, sub,
                                    f"{s['label']} x {name} record, nominal "
                                    "installation, noise 3 sigma 5 %, irw smoother", i)
        rows.append(row)
    return rows


def numpy_smoother(F, Q, H, m0, P0, fit, y, R):
    """Kalman filter + RTS smoother in numpy, one sample per Python step (the baseline): each
    sample observed through its fit z = fit y, covariance fit diag(R) fit^T, as jifem's. The
    filtered covariance is symmetrised after each update: without it the cantilever's
    smoothed means parted from jifem's by 0.37 of the largest state over 2,000 samples
    (6e-13 over 300), the asymmetry growing step by step."""
    import numpy as np
    T, nx = y.shape[0], m0.shape[0]
    ms, Ps = np.empty((T, nx)), np.empty((T, nx, nx))
    m, P = m0, P0
    for t in range(T):
        z, Rz = fit @ y[t], (fit * R[t]) @ fit.T
        S = H @ P @ H.T + Rz
        K = np.linalg.solve(S, H @ P).T
        m = m + K @ (z - H @ m)
        P = P - K @ S @ K.T
        P = 0.5 * (P + P.T)  # as jifem's: unsymmetrised, the covariance drifts off (below)
        ms[t], Ps[t] = m, P
        m, P = F @ m, F @ P @ F.T + Q
    out = np.empty_like(ms)
    out[-1], Pn = ms[-1], Ps[-1]
    for t in range(T - 2, -1, -1):
        Pp = F @ Ps[t] @ F.T + Q
        E = np.linalg.solve(Pp, F @ Ps[t]).T
        out[t] = ms[t] + E @ (out[t + 1] - F @ ms[t])
        Pn = Ps[t] + E @ (Pn - Pp) @ E.T
    return out


def speed(s, size, key, repeats, T=None, n_numpy=100_000, prior=None,
          methods=("sequential", "numpy", "parallel")):
    """Samples/s of each of ``methods`` on one record of ``T`` samples (each row emitted as
    soon as it is measured). The jifem rows: ``compile_s`` the ahead-of-time lowering and
    compilation alone (``jax.jit(...).lower(...).compile()``), ``median_s`` the median of
    ``repeats`` runs of the compiled program (so a million-sample record runs ``repeats``
    times, not once more for the compile). The parallel row's difference from the sequential
    one is measured where both ran in the same process."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jifem.records import Hyper, noise_variances, run_record, state_space
    T = T or SIZES[size]["speed_T"]
    load = 1.0 + 0.5 * jnp.sin(jnp.arange(T) / 50.0)
    y = _strains(s, key, load, misplaced=False)
    R = noise_variances(s["model"], y, 0.0)
    prior = prior or names.DEFAULT_PRIOR
    ss = state_space(s["model"], R, Hyper(), prior)
    common = {"part": "speed", "structure": s["name"], "prior": prior,
              "n_states": int(ss.F.shape[0]), "n_readings": int(y.shape[1])}
    outs = {}

    def smoother(method):
        t0 = time.perf_counter()
        run = run_record.lower(ss, y, R, method=method, block=4096).compile()
        c = time.perf_counter() - t0
        ts = []
        for _ in range(max(repeats, 1)):
            t0 = time.perf_counter()
            post = jax.block_until_ready(run(ss, y, R))
            ts.append(time.perf_counter() - t0)
        med = float(np.median(ts))
        outs[method] = np.asarray(post.out_mean)
        return {**common, "method": method, "samples": T, "block": 4096, "compile_s": c,
                "median_s": med, "repeats": len(ts), "samples_per_s": T / med}

    for method in methods:
        if method != "numpy":
            row = smoother(method)
            if method == "parallel" and "sequential" in outs:
                seq, par = outs["sequential"], outs["parallel"]
                scale = np.max(np.abs(seq), axis=0)
                live = scale > 0  # the supports' dofs are zero
                row["max_rel_diff_vs_sequential"] = float(
                    np.max(np.abs(par - seq)[:, live] / scale[live]))
            yield row
            continue
        n_np = min(T, n_numpy)
        # the same whitened model (jifem.records.state_space): each sample's fit L^-1 P eps
        args = [np.asarray(a) for a in (ss.F, ss.Q, ss.H, ss.m0, ss.P0, ss.patterns.P[0])]
        t0 = time.perf_counter()
        ref = numpy_smoother(*args, np.asarray(y[:n_np]), np.asarray(R[:n_np]))
        dt = time.perf_counter() - t0
        ref = ref @ np.asarray(ss.Mx).T
        sub = outs.get("sequential") if n_np == T else None
        if sub is None:
            sub = np.asarray(run_record(ss, y[:n_np], R[:n_np], method="sequential",
                                        block=4096).out_mean)
        live = np.max(np.abs(sub), axis=0) > 0
        yield {**common, "method": "numpy", "samples": n_np, "median_s": dt,
               "samples_per_s": n_np / dt, "max_rel_diff_vs_sequential": float(
                   np.max(np.abs(ref - sub)[:, live] / np.max(np.abs(sub), axis=0)[live]))}


def agreement(s, key, lengths, prior=None, block=4096):
    """The parallel smoother and filter against the sequential ones over records of each length
    (blocks of ``block``, as ``sense``): the largest difference of any output's mean, relative to
    that output's largest value and to its posterior std at that sample, and of its variance."""
    import jax.numpy as jnp
    import numpy as np

    from jifem.records import Hyper, noise_variances, run_record, state_space
    prior = prior or names.DEFAULT_PRIOR
    for T in lengths:
        load = 1.0 + 0.5 * jnp.sin(jnp.arange(T) / 50.0)
        y = _strains(s, key, load, misplaced=False)
        R = noise_variances(s["model"], y, 0.0)
        ss = state_space(s["model"], R, Hyper(), prior)
        for smooth in (True, False):
            t0 = time.perf_counter()
            a = run_record(ss, y, R, smooth=smooth, method="sequential", block=block)
            b = run_record(ss, y, R, smooth=smooth, method="parallel", block=block)
            ma, mb, va = (np.asarray(x) for x in (a.out_mean, b.out_mean, a.out_var))
            live = np.max(np.abs(ma), axis=0) > 0
            d = np.abs(ma - mb)[:, live]
            sd = np.sqrt(np.maximum(va[:, live], 0.0))
            yield {"part": "agreement", "structure": s["name"], "prior": prior, "samples": T,
                   "block": block, "smoother": "smooth" if smooth else "filter",
                   "max_diff_over_largest": float(np.max(d / np.max(np.abs(ma), 0)[live])),
                   "max_diff_over_std": float(np.max(d / sd)),
                   "max_var_rel_diff": float(np.max(np.abs(va - np.asarray(b.out_var))[:, live]
                                                    / va[:, live])),
                   "loglik_rel_diff": float(abs(a.loglik - b.loglik) / abs(a.loglik)),
                   "wall_s": time.perf_counter() - t0}


def main(argv=None) -> int:
    p = _common.parser(__doc__.splitlines()[0])
    p.add_argument("--parts", default="calibration,accuracy,speed",
                   help="comma-separated from calibration, accuracy, speed, agreement (the "
                        "parallel scan against the sequential one over --lengths)")
    p.add_argument("--lengths", default="2000,20000,200000",
                   help="record lengths of the agreement part (comma-separated)")
    p.add_argument("--installs", type=int, default=None)
    p.add_argument("--samples", type=int, default=None)
    p.add_argument("--speed-samples", type=int, default=None)
    p.add_argument("--numpy-samples", type=int, default=100_000)
    p.add_argument("--speed-methods", default="sequential,numpy,parallel",
                   help="the speed part's smoothers, in this order (comma-separated from "
                        "sequential, numpy, parallel)")
    p.add_argument("--structure", choices=tuple(SETUPS), default="cantilever")
    p.add_argument("--method", choices=("parallel", "sequential"), default="parallel",
                   help="the calibration's smoother (the same posterior; sequential compiles "
                        "in seconds)")
    p.add_argument("--wing-form", choices=("end", "distributed"), default=WING_FORM,
                   help="the wing spar's member form (default distributed; the model file's: end)")
    p.add_argument("--prior", choices=names.PRIORS, default=names.DEFAULT_PRIOR,
                   help="prior of the calibration and speed parts (accuracy runs both)")
    args = p.parse_args(argv)
    _common.setup_jax()
    import jax
    s = _wing(form=args.wing_form) if args.structure == "wing" else SETUPS[args.structure]()
    key = jax.random.key(0)
    parts = args.parts.split(",")
    rep = _common.Reporter("records", args.size, args.out)
    if "calibration" in parts:
        rep.emit(**calibration(s, args.size, jax.random.fold_in(key, 1), args.installs,
                               args.samples, args.prior, args.method))
    if "accuracy" in parts:
        figures = None if args.figures is None else _common.figures_dir(args.figures)
        for r in accuracy(s, args.size, jax.random.fold_in(key, 2), args.samples, figures):
            rep.emit(**r)
    if "speed" in parts:
        for r in speed(s, args.size, jax.random.fold_in(key, 3), args.repeats or 3,
                       args.speed_samples, args.numpy_samples, args.prior,
                       tuple(args.speed_methods.split(","))):
            rep.emit(**r)
    if "agreement" in parts:
        for r in agreement(s, jax.random.fold_in(key, 4),
                           [int(t) for t in args.lengths.split(",")], args.prior):
            rep.emit(**r)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
