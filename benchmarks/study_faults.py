"""A faulty grating on the wing: detected, named and excluded (issue #25, "Must show").

The model: the wing with one inverse member over the main spar and the 24 gratings chosen on it
(``examples/wing-frame/model-spar.toml``, ``layout-24-spar.json``; end form: 6 parameters, 18
spare readings). Samples: every load case of the model file (Table 8's 11 steps) times N draws of
the paper's perturbation model (misplaced gratings, dx 5 % of the piece, dtheta = dbeta = 9 deg,
3 sigma noise 5 %; the forward model's exact strains at the misplaced sites,
:func:`jifem.uncertainty.sampling.measured_strains`). Each faulty sample gets an offset of b
microstrain (random sign) on one grating chosen at random. The check is ``jifem sense --check``'s
(:func:`jifem.io.strain_csv.check_patterns`: the residual statistic against the analytic error
model's covariance, chi-square, alpha = 0.05 per sample):

- false alarms: flagged fault-free samples (target <= 5 %);
- detection at 300 microstrain (target >= 95 %), the right grating named (target >= 90 %);
- the reconstruction of the faulty samples without their suspects (``--exclude-suspect``:
  the suspect, and the next while the sample is still flagged, :func:`exclude_suspects`): the
  p95 over the draws of the RMSD over the 16 points of u, v, w, per load case and dof, against
  the fault-free one (target: worst ratio <= 1.10; ``p95_ratio_excluded``), the same pooled
  over the load cases per dof (``p95_pooled_ratio_excluded``), and the price of the lost
  grating itself: the fault-free samples reconstructed without the same grating
  (``p95_ratio_lost_fault_free``, what no check can win back);
- detection and naming rates against the offset, 50-500 microstrain, as a figure
  (``--figure``, default benchmarks/results/faults_detection.png).

``--persistent``: the fault of the must-show as it happens, a *persistent* offset (300
microstrain, random sign) on one grating, the same in every sample of an installation; each
of the 24 gratings in turn (each equally likely to be the one). Each draw is one installation
(its misplaced gratings, gauge errors); its 11 load steps are the samples reconstructed, and
its *record* (``--record`` repetitions of the 11 steps, each at a load factor in [0.2, 1],
fresh noise, the same misplacement: :func:`samples`) is what a calibration reads. The
remedies, all against the fault-free samples reconstructed with all gratings:

- (a) the per-sample exclusion above (``--check --exclude-suspect``); with ``--gls`` also
  refitted by generalised least squares (:func:`gls_outputs`), against the fault-free samples
  by least squares and by the same GLS;
- (b) the calibration of the installation's record with the library's bare defaults
  (:func:`jifem.io.strain_csv.record_calibration`: the installation's systematic part in the
  standard errors, no tolerance), its suspects' readings corrected
  (:func:`jifem.uncertainty.calibration.correct`) and reconstructed with all gratings;
- (c) the record's suspects left out of every sample (reconstructed without them);
- (d) (b), then (a) on the corrected samples (a fault the record misnamed is still caught
  per sample);
- (e) (c), then (a) on what remains (``exclude_suspects(..., calibration=cal)``: the
  record's suspects left out of every sample, then the per-sample check and exclusion);
- the price of the grating itself: the fault-free samples without it.

Also: sound gratings called suspect in the fault-free records (and their z-scores' spread,
1 if the error model is right), the faulty grating named ``suspect offset`` out of draws x 24
records, and, on ``--gain-installations`` of them, the grating reading 60 % named ``suspect
gain``. Where (a) and (c) lose over the oracle (``loss_<remedy>_<class>``, :data:`CLASSES`):
the faulty samples missed, named (the faulty grating left out alone), named with sound gratings
left out too, or misnamed, each class's share per grating and the pooled ratio were the
oracle's (the grating known and left out) used in its samples. The p95 RMSD ratios pooled over every sample and grating (u, v, w) and the worst load
step and dof (p95 over the draws of one step, pooled over the gratings) go to
``--persistent-out`` (benchmarks/results/faults_persistent.jsonl).

    python benchmarks/study_faults.py --draws 400
    nice -n 10 python benchmarks/study_faults.py --persistent --gls --draws 100 --seed 101

``--tests``: the w-test (``check_patterns``, the default) against the omnibus chi-square test
(``residual_check(..., test="chi2")``) on the same samples and faults as the main study: false
alarms per load step and pooled, detection at 300 microstrain, each step's largest |strain|,
and the p95 RMSD ratios pooled (u, v, w) of the faulty samples after ``exclude_suspects`` at a
looser threshold (alpha 0.2, 0.5, 0.9) and with one suspect at most (``max_excluded=1``)
(``--tests-out``, benchmarks/results/faults_tests.jsonl).

    nice -n 19 python benchmarks/study_faults.py --tests --draws 400

``--reach``: which gratings a gain can be told on: per grating, the mean |strain| over the
fault-free records of the installations (``--record`` repetitions of the 11 steps, as
``--persistent``) and the median of the gain's standard error of their calibration
(``--reach-out``, benchmarks/results/faults_reach.jsonl).

    nice -n 19 python benchmarks/study_faults.py --reach --draws 20 --seed 101
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
OFFSETS = (50, 100, 150, 200, 250, 300, 350, 400, 450, 500)


def samples(model, n_draws: int, seed: int, record: int = 0):
    """(eps (n_loads, N, n) mm/mm, reference (n_loads, N, n_points, 3) mm) over every load case
    and draw (each draw one installation: its misplacement, gauge errors and noise), and with
    ``record`` > 0 each installation's record (N, n_loads * record, n): the same misplaced
    gratings under every load step ``record`` times, each at a load factor drawn in [0.2, 1]
    with fresh noise (a record of one installation under loads that vary), else None."""
    import jax  # noqa: PLC0415

    from jifem.io.model_file import model_operator  # noqa: PLC0415
    from jifem.placement.criteria import robust_model  # noqa: PLC0415
    from jifem.placement.problem import model_problem  # noqa: PLC0415
    from jifem.uncertainty import perturbation as pert  # noqa: PLC0415
    from jifem.uncertainty import sampling as mc  # noqa: PLC0415
    from jifem.uncertainty.readout import readout  # noqa: PLC0415

    problem = model_problem(model)
    fm = robust_model(problem, np.asarray(model.sites.member), jax.random.key(seed),
                      estimator="montecarlo", n_draws=n_draws)
    op = model_operator(model)
    n = len(model.names)
    Gp = np.asarray(op.G_points)[:, :3, :].reshape(-1, n)
    if record:  # the installations' records: misplacement and gauge of each draw, fresh noise
        fresh = pert.draw(jax.random.key(seed + 1000), n_draws * record, n)
        rec_draws = fresh._replace(u=jnp_repeat(fm.draws.u, record),
                                   g=jnp_repeat(fm.draws.g, record))
        factor = np.random.default_rng(seed + 1000).uniform(0.2, 1.0, (len(fm.load_scale),
                                                                      n_draws * record))
    eps, ref, rec = [], [], []
    measured = jax.jit(mc.measured_strains)
    for c, shape in enumerate(np.asarray(fm.load_shape)):
        sol = jax.tree_util.tree_map(lambda a: a[shape], fm.solutions)
        setup = readout(fm.model, sol, fm.chain, model.sites, fm.pieces, Gp, fm.reference[shape])
        scale = float(fm.load_scale[c])
        eps.append(np.asarray(measured(fm.draws, setup, fm.perturbation)) * scale)
        ref.append(np.broadcast_to(np.asarray(fm.reference[shape]) * scale,
                                   (n_draws,) + fm.reference.shape[1:]))
        if record:
            r = np.asarray(measured(rec_draws, setup, fm.perturbation)) * scale
            rec.append((r * factor[c][:, None]).reshape(n_draws, record, n))
    recs = np.concatenate(rec, axis=1) if record else None  # (N, n_loads * record, n)
    return np.stack(eps), np.stack(ref), recs


def gls_outputs(cache, eps, widths):
    """Outputs of samples (n, n_sites) mm/mm (NaN: not read) by generalised least squares:
    each section's fit weighted by 1 / v, v the perturbation model's variance of each reading
    (first order, as :func:`jifem.uncertainty.residuals.reading_variances`: the site Jacobians
    J = D p of the least-squares fit p of the sample's pattern), one small solve per sample (a
    study's estimator, not ``sense``'s)."""
    import jax.numpy as jnp  # noqa: PLC0415

    from jifem.inverse.patterns import group_patterns  # noqa: PLC0415
    from jifem.uncertainty import moments as error_model  # noqa: PLC0415
    from jifem.uncertainty.perturbation import paper_perturbation  # noqa: PLC0415

    pb = cache.basis
    missing = ~np.isfinite(eps)
    e = np.where(missing, 0.0, eps)
    p_ls = np.empty((e.shape[0], pb.G_par.shape[1]))
    patterns, inverse = group_patterns(missing)
    for k, pat in enumerate(patterns):
        rows = np.flatnonzero(inverse == k)
        p_ls[rows] = e[rows] @ cache.get(pat).P.T
    J = np.einsum("ikp,np->nik", pb.D, p_ls)
    sens = error_model.SiteSensitivity(eps=jnp.asarray(e), jac=jnp.asarray(J),
                                       hess=jnp.zeros(J.shape + (3,)))
    v = np.asarray(error_model.reading_moments(sens, widths, paper_perturbation(), 1)[0])
    w = np.where(missing, 0.0, 1.0 / np.maximum(v, 1e-30))
    p = np.zeros_like(p_ls)
    for blk, c in zip(pb.blocks, pb.cols):
        A, wb = blk.A, w[:, blk.sites]
        M = np.einsum("gi,ng,gj->nij", A, wb, A)
        r = np.einsum("gi,ng,ng->ni", A, wb, e[:, blk.sites])
        p[:, c] = np.linalg.solve(M, r[..., None])[..., 0]
    return p @ pb.G_par.T


#: :func:`sample_class`'s classes of a faulty sample after a check (where a remedy loses).
CLASSES = ("missed", "named", "named_and_others", "misnamed")


def sample_class(flagged, faulty_out, others_out):
    """Index into :data:`CLASSES` per sample: not flagged, the faulty grating left out alone,
    with sound ones, or not left out though flagged (``flagged``, ``faulty_out``, ``others_out``
    bool, broadcast)."""
    f, j, o = (np.asarray(a, bool) for a in (flagged, faulty_out, others_out))
    return np.where(~f, 0, np.where(~j, 3, np.where(o, 2, 1)))


def jnp_repeat(a, k):
    """Each row of ``a`` repeated ``k`` times in place (row d at rows d k .. d k + k - 1)."""
    import jax.numpy as jnp  # noqa: PLC0415

    return jnp.repeat(jnp.asarray(a), k, axis=0)


def wing_setup(args, record: int = 0):
    """The wing's 24 gratings, its perturbed samples (n_loads, N, n) and references, the
    operator rows of every output and the pattern cache: what both studies start from (and
    with ``record`` each installation's record, :func:`samples`)."""
    from jifem.io.model_file import model_operator  # noqa: PLC0415
    from jifem.io.strain_csv import missing_patterns, reading_widths  # noqa: PLC0415

    model = C.wing_spar_24()
    n = len(model.names)
    eps, ref, recs = samples(model, args.draws, args.seed, record)
    op = model_operator(model)
    Gall = np.concatenate([np.asarray(op.G), np.asarray(op.G_points).reshape(-1, n)])
    out = (model, n, eps, ref, Gall, np.asarray(op.G).shape[0],
           missing_patterns(model, Gall), reading_widths(model))
    return out + (recs,) if record else out

def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=400, help="draws per load case")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--alpha", type=float, default=0.05)
    ap.add_argument("--figure", default=os.path.join(HERE, "results", "faults_detection.png"))
    ap.add_argument("--out", default=os.path.join(HERE, "results", "faults.jsonl"))
    ap.add_argument("--persistent", action="store_true",
                    help="the persistent-offset study instead (module docstring)")
    ap.add_argument("--record", type=int, default=10,
                    help="--persistent: each installation's record, repetitions of the load "
                    "steps (each at a random load factor)")
    ap.add_argument("--gls", action="store_true",
                    help="--persistent: also the exclusion refitted by generalised least squares "
                    "(weights 1 / the perturbation model's reading variances)")
    ap.add_argument("--gain-installations", type=int, default=20,
                    help="--persistent: installations whose records also get a 0.6 gain")
    ap.add_argument("--persistent-out",
                    default=os.path.join(HERE, "results", "faults_persistent.jsonl"))
    ap.add_argument("--tests", action="store_true",
                    help="the w-test against the chi-square test instead (module docstring)")
    ap.add_argument("--tests-out", default=os.path.join(HERE, "results", "faults_tests.jsonl"))
    ap.add_argument("--reach", action="store_true",
                    help="per grating, its mean strain and gain standard error (docstring)")
    ap.add_argument("--reach-out", default=os.path.join(HERE, "results", "faults_reach.jsonl"))
    args = ap.parse_args(argv)
    C.setup_jax()
    if args.reach:
        return gain_reach(args)
    if args.persistent:
        return persistent(args)
    if args.tests:
        return compare_tests(args)
    from jifem.io.strain_csv import check_patterns, exclude_suspects  # noqa: PLC0415
    from jifem.inverse.patterns import reconstruct_missing  # noqa: PLC0415

    model, n, eps, ref, Gall, n_nodes, cache, widths = wing_setup(args)
    n_loads, N = eps.shape[:2]
    flat, which, sign = faulted_samples(eps, args.seed)

    def points(u):  # (M, n_out) -> (n_loads, N, n_points, 3)
        return u[:, n_nodes:].reshape(n_loads, N, -1, 6)[..., :3]

    def rmsd(u):  # (n_loads, N, 3)
        err = points(u) - ref
        return np.sqrt(np.mean(err * err, axis=2))

    def p95_rmsd(u):  # (n_loads, 3)
        return np.quantile(rmsd(u), 0.95, axis=1)

    def p95_pooled(u):  # (3,) over every load case and draw
        return np.quantile(rmsd(u).reshape(-1, 3), 0.95, axis=0)

    fault0, _, _, _ = check_patterns(cache, flat, widths, args.alpha)
    u0 = flat @ Gall.T
    q0 = p95_rmsd(u0)
    rows = []
    for b in OFFSETS:
        bad = flat.copy()
        bad[np.arange(flat.shape[0]), which] += sign * b * 1e-6
        fault, suspect, _, _ = check_patterns(cache, bad, widths, args.alpha)
        row = dict(offset_microstrain=b, detected=float(fault.mean()),
                   named=float((fault & (suspect == which)).mean()),
                   named_given_detected=float((suspect == which)[fault].mean())
                   if fault.any() else float("nan"))
        if b == 300:
            excl, _, _ = exclude_suspects(cache, bad, widths, args.alpha)
            u1, _, _ = reconstruct_missing(cache, excl)
            q1 = p95_rmsd(u1)
            qf = p95_rmsd(bad @ Gall.T)
            lost = flat.copy()  # the price of losing the grating itself (no fault)
            lost[np.arange(flat.shape[0]), which] = np.nan
            ql = p95_rmsd(reconstruct_missing(cache, lost)[0])
            row.update(p95_ratio_excluded=float(np.max(q1 / q0)),
                       p95_ratio_lost_fault_free=float(np.max(ql / q0)),
                       p95_pooled_ratio_excluded=(p95_pooled(u1) / p95_pooled(u0)).tolist(),
                       p95_ratio_faulty=float(np.max(qf / q0)),
                       p95_fault_free_mm=q0.max(axis=0).tolist(),
                       p95_excluded_mm=q1.max(axis=0).tolist())
        rows.append(row)
        print(json.dumps(row), flush=True)
    head = dict(study="faults", model="wing spar, 24 gratings (layout-24-spar.json)",
                samples=int(flat.shape[0]), load_cases=n_loads, draws=N, alpha=args.alpha,
                false_alarm=float(fault0.mean()))
    print(json.dumps(head), flush=True)
    r300 = next(r for r in rows if r["offset_microstrain"] == 300)
    verdict = dict(false_alarm_ok=head["false_alarm"] <= 0.05, detected_ok=r300["detected"] >= 0.95,
                   named_ok=r300["named"] >= 0.90, excluded_ok=r300["p95_ratio_excluded"] <= 1.10)
    print(json.dumps(verdict), flush=True)
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as f:
            for r in [head, *rows, verdict]:
                f.write(json.dumps(r) + "\n")
    if args.figure and args.figure != "none":
        import matplotlib  # noqa: PLC0415

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt  # noqa: PLC0415

        fig, ax = plt.subplots(figsize=(6, 4))
        b = [r["offset_microstrain"] for r in rows]
        ax.plot(b, [100 * r["detected"] for r in rows], "o-", label="detected")
        ax.plot(b, [100 * r["named"] for r in rows], "s-", label="detected, right grating named")
        ax.axhline(100 * head["false_alarm"], color="gray", ls=":",
                   label=f"false alarms (fault-free): {100 * head['false_alarm']:.1f} %")
        ax.set_xlabel("offset on one grating, microstrain")
        ax.set_ylabel("% of samples")
        ax.set_ylim(0, 102)
        ax.set_title(f"wing spar, 24 gratings: residual test, alpha = {args.alpha:g}")
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right")
        fig.tight_layout()
        os.makedirs(os.path.dirname(os.path.abspath(args.figure)), exist_ok=True)
        fig.savefig(args.figure, dpi=120)
        print(f"figure: {args.figure}", file=sys.stderr)
    return 0


def faulted_samples(eps, seed: int):
    """The study's samples, flat (M, n_sites), and per sample the grating that fails and the
    sign of its offset (one generator of ``seed``: the main study and ``--tests`` share them)."""
    flat = eps.reshape(-1, eps.shape[-1])
    rng = np.random.default_rng(seed)
    which = rng.integers(0, flat.shape[1], flat.shape[0])
    return flat, which, rng.choice([-1.0, 1.0], flat.shape[0])


def compare_tests(args, offset: float = 300.0) -> int:
    """The w-test against the chi-square test (module docstring, ``--tests``): the main study's
    samples and faults (same seed, grating and sign per sample)."""
    from jifem.inverse.patterns import reconstruct_missing  # noqa: PLC0415
    from jifem.io.strain_csv import check_patterns, exclude_suspects  # noqa: PLC0415
    from jifem.uncertainty.perturbation import paper_perturbation  # noqa: PLC0415
    from jifem.uncertainty.residuals import reading_variances, residual_check  # noqa: PLC0415

    model, n, eps, ref, Gall, n_nodes, cache, widths = wing_setup(args)
    n_loads, N = eps.shape[:2]
    flat, which, sign = faulted_samples(eps, args.seed)
    bad = flat.copy()
    bad[np.arange(flat.shape[0]), which] += sign * offset * 1e-6
    pert = paper_perturbation()
    op = cache.get(np.zeros(n, bool))

    def flagged(e, test):  # (M,) bool
        if test == "w":
            return check_patterns(cache, e, widths, args.alpha)[0]
        v = reading_variances(cache.basis, op.P, e, widths, pert)
        return np.asarray(residual_check(cache.basis, e, v, args.alpha, None,
                                         float(pert.temperature_sigma), test="chi2").fault)

    names = [c.name for c in model.loads]
    rows = []
    for test in ("w", "chi2"):
        free = flagged(flat, test).reshape(n_loads, N)
        row = dict(test=test, offset_microstrain=offset, alpha=args.alpha, draws=N,
                   false_alarm=float(free.mean()), detected=float(flagged(bad, test).mean()),
                   false_alarm_per_step=dict(zip(names, free.mean(axis=1).tolist())))
        rows.append(row)
        print(json.dumps(row), flush=True)
    rows.append(dict(max_abs_strain_microstrain=dict(zip(
        names, (1e6 * np.abs(eps).max(axis=(1, 2))).tolist()))))
    print(json.dumps(rows[-1]), flush=True)

    def p95_pooled(u):  # (3,) the p95 over every step and draw of the RMSD over the points
        err = u[:, n_nodes:].reshape(n_loads, N, -1, 6)[..., :3] - ref
        return np.quantile(np.sqrt(np.mean(err * err, axis=2)).reshape(-1, 3), 0.95, axis=0)

    q0 = p95_pooled(flat @ Gall.T)
    for alpha, most in ((args.alpha, 3), (0.2, 3), (0.5, 3), (0.9, 3), (args.alpha, 1)):
        excl = exclude_suspects(cache, bad, widths, alpha, max_excluded=most)[0]
        rows.append(dict(exclusion_alpha=alpha, max_excluded=most, p95_pooled_ratio_excluded=(
            p95_pooled(reconstruct_missing(cache, excl)[0]) / q0).tolist()))
        print(json.dumps(rows[-1]), flush=True)
    if args.tests_out:
        with open(args.tests_out, "w") as f:
            for r in rows:
                f.write(json.dumps(r) + "\n")
    return 0


def gain_reach(args) -> int:
    """Per grating, the mean |strain| over the installations' fault-free records and the median
    standard error of its calibrated gain (module docstring, ``--reach``)."""
    from jifem.io.strain_csv import record_calibration  # noqa: PLC0415

    model, n, eps, ref, Gall, n_nodes, cache, widths, recs = wing_setup(args, args.record)
    se = np.stack([record_calibration(cache, recs[d], widths).gain_se for d in range(len(recs))])
    mean = 1e6 * np.abs(recs).mean(axis=(0, 1))
    rows = [dict(study="faults_reach", draws=len(recs), seed=args.seed, record=args.record)]
    rows += [dict(grating=name, mean_abs_strain_microstrain=float(m),
                  gain_se_median=float(np.nanmedian(s)))
             for name, m, s in zip(model.names, mean, se.T)]
    for r in rows:
        print(json.dumps(r), flush=True)
    if args.reach_out:
        with open(args.reach_out, "w") as f:
            for r in rows:
                f.write(json.dumps(r) + "\n")
    return 0


def persistent(args, offset: float = 300.0, gain: float = 0.6) -> int:
    """The persistent-offset study (module docstring, ``--persistent``)."""
    import time  # noqa: PLC0415

    from jifem.io.strain_csv import exclude_suspects, record_calibration  # noqa: PLC0415
    from jifem.inverse.patterns import reconstruct_missing  # noqa: PLC0415
    from jifem.uncertainty.calibration import correct  # noqa: PLC0415

    t0 = time.perf_counter()
    model, n, eps, ref, Gall, n_nodes, cache, widths, recs = wing_setup(args, args.record)
    n_loads, N = eps.shape[:2]
    flat = eps.reshape(-1, n)  # row c N + d: load step c, installation d
    sign = np.random.default_rng(args.seed).choice([-1.0, 1.0], n)
    names = list(model.names)
    n_gain = min(N, args.gain_installations)

    def rmsd(u):  # (n_loads, N, 3)
        err = u[:, n_nodes:].reshape(n_loads, N, -1, 6)[..., :3] - ref
        return np.sqrt(np.mean(err * err, axis=2))

    def suspects(cal):
        return np.isin(cal.status, (1, 2, 3))

    r0 = rmsd(flat @ Gall.T)
    r0_gls = rmsd(gls_outputs(cache, flat, widths)) if args.gls else None
    r_gls = []
    free_flags, zc, zg = [], [], []  # sound gratings called suspect in the fault-free records
    for d in range(N):
        cal = record_calibration(cache, recs[d], widths)
        free_flags.append(int(suspects(cal).sum()))
        zc.append(cal.offset / cal.offset_se)
        zg.append((cal.gain - 1.0) / cal.gain_se)
    zc, zg = np.concatenate(zc), np.concatenate(zg)
    z_std = dict(offset=float(np.nanstd(zc)), gain=float(np.nanstd(zg)),
                 offset_max=float(np.nanmax(np.abs(zc))), gain_max=float(np.nanmax(np.abs(zg))))
    print(json.dumps(dict(fault_free_records=N, records_with_a_false_flag=sum(
        f > 0 for f in free_flags), false_flags=sum(free_flags), z_sound=z_std)), flush=True)
    cls_a, cls_c = [], []  # where (a) and (c) lose over the oracle: sample_class per sample
    r_excl, r_cal, r_cax, r_rex, r_rxx, r_lost, r_raw, cals = [], [], [], [], [], [], [], []
    for j in range(n):
        b = np.zeros(n)
        b[j] = sign[j] * offset * 1e-6
        bad = flat + b
        ex, excl, first = exclude_suspects(cache, bad, widths, args.alpha)
        cls_a.append(sample_class(first[0], excl[:, j], excl.sum(axis=1) > 1)
                     .reshape(n_loads, N))
        r_excl.append(rmsd(reconstruct_missing(cache, ex)[0]))
        if args.gls:
            r_gls.append(rmsd(gls_outputs(cache, ex, widths)))
        fixed, dropped, rechecked = np.empty_like(bad), np.empty_like(bad), np.empty_like(bad)
        cls_c.append(np.zeros((n_loads, N), int))
        hits, flags, errs, ghits, gflags = 0, 0, [], 0, 0
        for d in range(N):
            rows = np.arange(n_loads) * N + d
            cal = record_calibration(cache, recs[d] + b, widths)  # the library's defaults
            fixed[rows] = correct(bad[rows], cal)
            dropped[rows] = np.where(suspects(cal), np.nan, bad[rows])  # (c): without them
            rechecked[rows] = exclude_suspects(cache, bad[rows], widths, args.alpha,
                                               calibration=cal)[0]  # (e): (c), then checked
            cls_c[-1][:, d] = sample_class(suspects(cal).any(), suspects(cal)[j],
                                           suspects(cal).sum() > 1)
            hits += int(cal.status[j] in (2, 3))
            flags += int(suspects(cal).sum() - suspects(cal)[j])
            errs.append(abs(cal.offset[j] - b[j]) * 1e6)
            if d < n_gain:  # the same grating reading 60 % instead
                rg = recs[d].copy()
                rg[:, j] *= gain
                calg = record_calibration(cache, rg, widths)
                ghits += int(calg.status[j] in (1, 3))
                gflags += int(suspects(calg).sum() - suspects(calg)[j])
        r_cal.append(rmsd(fixed @ Gall.T))
        again, _, _ = exclude_suspects(cache, fixed, widths, args.alpha)  # (d) then checked
        r_cax.append(rmsd(reconstruct_missing(cache, again)[0]))
        r_rex.append(rmsd(reconstruct_missing(cache, dropped)[0]))
        r_rxx.append(rmsd(reconstruct_missing(cache, rechecked)[0]))
        lost = flat.copy()  # the price of the grating itself: fault-free samples without it
        lost[:, j] = np.nan
        r_lost.append(rmsd(reconstruct_missing(cache, lost)[0]))
        r_raw.append(rmsd(bad @ Gall.T))
        cals.append(dict(grating=names[j], offset_microstrain=float(b[j] * 1e6),
                         offset_named=hits, offset_false_flags=flags,
                         offset_error_median_microstrain=float(np.median(errs)),
                         offset_error_max_microstrain=float(np.max(errs)),
                         gain_named=ghits, gain_false_flags=gflags))
        print(json.dumps(cals[-1]), flush=True)

    def ratios(rs, r0=r0):  # rs: list over j of (n_loads, N, 3)
        pooled = np.concatenate([r.reshape(-1, 3) for r in rs])
        q_all = np.quantile(pooled, 0.95, axis=0) / np.quantile(r0.reshape(-1, 3), 0.95, axis=0)
        per = np.quantile(np.concatenate(rs, axis=1), 0.95, axis=1)  # (n_loads, 3)
        q0 = np.quantile(r0, 0.95, axis=1)
        return q_all.tolist(), float(np.max(per / q0))

    row = dict(study="faults_persistent", offset_microstrain=offset, gain=gain,
               model="wing spar, 24 gratings (layout-24-spar.json)", draws=N, load_cases=n_loads,
               seed=args.seed, samples_per_grating=int(flat.shape[0]), alpha=args.alpha,
               calibration="library defaults (record_calibration: scatter noise, the "
               "installation's systematic part, no tolerance)",
               record_samples_per_installation=int(recs.shape[1]),
               fault_free_records_with_a_false_flag=sum(f > 0 for f in free_flags),
               fault_free_false_flags=sum(free_flags), fault_free_z_std=z_std)
    for name, rs in (("excluded", r_excl), ("calibrated", r_cal),
                     ("calibrated_then_excluded", r_cax),
                     ("record_named_excluded", r_rex),
                     ("record_named_then_excluded", r_rxx), ("lost_fault_free", r_lost),
                     ("as_read", r_raw)):
        pooled, worst = ratios(rs)
        row[f"p95_pooled_ratio_{name}"] = pooled
        row[f"p95_worst_step_ratio_{name}"] = worst
    if args.gls:  # the exclusion refitted by GLS: against LS fault-free, and GLS fault-free
        for name, ref0 in (("excluded_gls", r0), ("excluded_gls_vs_gls", r0_gls),
                           ("fault_free_gls", r0)):
            pooled, worst = ratios([r0_gls] if name == "fault_free_gls" else r_gls, ref0)
            row[f"p95_pooled_ratio_{name}"] = pooled
            row[f"p95_worst_step_ratio_{name}"] = worst
    for name, rs, cl in (("excluded", r_excl, cls_a), ("record_named_excluded", r_rex, cls_c)):
        cl = np.stack(cl)  # (n, n_loads, N)
        for k, what in enumerate(CLASSES):  # the pooled ratio were the oracle's there
            fix = [np.where((c == k)[..., None], lo, r) for c, lo, r in zip(cl, r_lost, rs)]
            row[f"loss_{name}_{what}"] = dict(fraction=float(np.mean(cl == k)),
                                             per_grating=np.sum(cl == k, axis=(1, 2)).tolist(),
                                             p95_pooled_ratio_oracle_there=ratios(fix)[0])
    row.update(offset_named=sum(c["offset_named"] for c in cals), offset_records=N * n,
               offset_false_flags=sum(c["offset_false_flags"] for c in cals),
               gain_named=sum(c["gain_named"] for c in cals), gain_records=n_gain * n,
               gain_false_flags=sum(c["gain_false_flags"] for c in cals),
               offset_error_max_microstrain=max(c["offset_error_max_microstrain"]
                                                for c in cals),
               seconds=time.perf_counter() - t0)
    print(json.dumps(row), flush=True)
    if args.persistent_out:
        with open(args.persistent_out, "w") as f:
            for r in [row, *cals]:
                f.write(json.dumps(r) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
