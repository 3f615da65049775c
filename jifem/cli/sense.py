"""``jifem sense MODEL STRAINS -o OUT.csv``: monitoring from files. A model file (TOML/JSON:
frame, sections, material, supports, gratings, forms, output points; docs/model-file.md) and a
strain CSV (one column per grating, one row per sample, comma-, semicolon- or tab-separated;
microstrain, strain, or wavelengths in nm; label or time columns carried through), or the same
columns as a binary record (.npz, .npy, .h5), give the displacements of every node and output
point per sample (mm, rad), through one fixed operator G."""

from __future__ import annotations

import sys
import warnings

from jifem import names


def register(sub) -> None:
    p = sub.add_parser("sense", help="displacements from a strain CSV and a model file",
                       description=__doc__)
    p.add_argument("model", help="model file (.toml or .json)")
    p.add_argument("strains", help="strain CSV: header of grating names (and of the model's "
                                   "[[sensors]], their readings in mm or rad), one row per "
                                   "sample; or a binary record of the same columns: .npz (one "
                                   "array per column), .npy (a structured array), .h5 (one "
                                   "dataset per column; needs h5py) (docs/model-file.md)")
    p.add_argument("-o", "--output", required=True,
                   help="output file (written atomically; never one of the inputs): CSV, or "
                        "binary by its extension, .npz, .npy or .h5, the same columns")
    p.add_argument("--delimiter", default=None,
                   help="column separator of the strain CSV: ',', ';' or 'tab' (default: detected "
                        "from the header; a binary record has none)")
    p.add_argument("--index-column", action="append", default=[], metavar="NAME",
                   help="a strain-file column carried to the output unchanged (a label or time; "
                        "repeatable; a leading time/sample/load column is recognised without it)")
    p.add_argument("--max-microstrain", type=float, default=2e4,
                   help="plausible |strain|, microstrain (default 2e4): a warning beyond it")
    p.add_argument("--strict", action="store_true",
                   help="refuse implausible strains instead of warning")
    p.add_argument("--uncertainty", nargs="?", const="full", choices=("full", "noise"),
                   default=None,
                   help="add a <column>_std column per displacement column: its standard "
                        "deviation under misplaced gratings (dx 5 %% of the member length, dtheta "
                        "and dbeta 9 deg) and strain noise (3 sigma 5 %%) (full, the default of "
                        "the bare flag), or the noise alone (noise); first order, from the "
                        "sample's own strains (docs/inverse.md)")
    p.add_argument("--drop", default="", metavar="G1,G2",
                   help="gratings not read (names separated by commas; besides the model's "
                        "[strains] drop): every sample is reconstructed without them, their "
                        "columns may be left out (docs/faults.md)")
    p.add_argument("--missing", choices=("error", "reconstruct"), default="error",
                   help="a NaN or empty strain cell: refused (error, default) or the sample "
                        "reconstructed without that grating, with a last status column (ok, "
                        "'without <names>', or 'unobservable: ...' with NaN outputs)")
    p.add_argument("--check", nargs="?", type=float, const=0.05, default=None, metavar="ALPHA",
                   help="residual test of each sample where a section has more gratings than "
                        "parameters, against the perturbation model's covariance (chi-square; "
                        "false-alarm rate ALPHA per sample, 0.05 for the bare flag): adds the "
                        "columns status (ok, fault, excluded, unchecked), suspect (the grating "
                        "whose exclusion explains the residual) and p_value (docs/faults.md)")
    p.add_argument("--exclude-suspect", action="store_true",
                   help="with --check, reconstruct a flagged sample without its suspect "
                        "(status excluded)")
    p.add_argument("--calibrate", default=None, metavar="REPORT.json",
                   help="write a calibration report of the file as a record: each grating's "
                        "gain (reads_percent: what fraction of what it should it reads) and "
                        "offset (microstrain) against its prediction from the other gratings of "
                        "its section, with standard errors (the record's noise and the "
                        "installation's misplacement, from the perturbation model) and a "
                        "status (ok, suspect gain, "
                        "suspect offset, not calibrated: a section without a spare reading) "
                        "(docs/faults.md)")
    p.add_argument("--calibrate-alpha", type=float, default=0.05, metavar="ALPHA",
                   help="significance of the calibration report: at most this chance that any "
                        "sound grating is called suspect (default 0.05)")
    rec = p.add_mutually_exclusive_group()
    rec.add_argument("--smooth", dest="record", action="store_const", const="smooth",
                     help="smooth the whole record (Kalman filter and RTS smoother over the "
                          "section-strain parameters, process noise fitted by the marginal "
                          "likelihood): the <column>_std columns become its posterior stds "
                          "(docs/records.md)")
    rec.add_argument("--filter", dest="record", action="store_const", const="filter",
                     help="the on-line filter instead: each sample from the samples up to it")
    p.add_argument("--prior", choices=names.PRIORS, default=names.DEFAULT_PRIOR,
                   help="prior of --smooth/--filter: integrated random walk (irw, default: "
                        "follows a slowly varying load by its slope) or random walk (rw) of the "
                        "parameters")
    p.add_argument("--systematic-scale", default="auto", metavar="auto|off|K",
                   help="the band's model part of --smooth/--filter with --uncertainty full: "
                        "auto (default) draws installations of the model file's forward frame "
                        "under its [[loads]] (fixed key; 200 per load case) and scales each "
                        "[[points]] output's systematic std by kappa = RMS error / RMS "
                        "first-order std (at least 1; nodes and models without [[loads]] keep "
                        "1); off: 1; K: that factor on every output (docs/records.md)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object on stdout: samples, output, systematic_scale "
                        "(null where no band's model part applies, else applied, draws, why, "
                        "kappa per output column)")
    p.add_argument("--chunk", type=int, default=4096,
                   help="rows per chunk, and samples per block of --smooth/--filter (default 4096)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=run)


def run(args) -> int:
    from jifem.io.strain_csv import sense
    if args.chunk < 1:
        raise ValueError(f"--chunk must be >= 1, got {args.chunk}")
    if not args.max_microstrain > 0:
        raise ValueError(f"--max-microstrain must be > 0, got {args.max_microstrain}")
    scale = args.systematic_scale
    if scale not in ("auto", "off"):
        try:
            scale = float(scale)
        except ValueError:
            raise ValueError(f"--systematic-scale must be auto, off or a number >= 1, got "
                             f"{args.systematic_scale!r}") from None
    summary = {}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        n = sense(args.model, args.strains, args.output, chunk=args.chunk,
                  progress=False if args.no_progress else None, delimiter=args.delimiter,
                  index_columns=args.index_column, strict=args.strict,
                  max_microstrain=args.max_microstrain, uncertainty=args.uncertainty,
                  drop=args.drop, missing=args.missing, check=args.check,
                  exclude_suspect=args.exclude_suspect, calibrate=args.calibrate,
                  calibrate_alpha=args.calibrate_alpha,
                  record=args.record, prior=args.prior, systematic_scale=scale,
                  summary=summary)
    for w in caught:
        print(f"jifem sense: warning: {w.message}", file=sys.stderr)
    info = summary.get("systematic_scale")
    if info is not None:
        print(f"jifem sense: the band's model part: {info['why']}", file=sys.stderr)
    print(f"jifem sense: {n} samples -> {args.output}", file=sys.stderr)
    if args.json:
        import json  # noqa: PLC0415

        print(json.dumps({"samples": n, "output": args.output, "systematic_scale": info}))
    if args.calibrate is not None:
        import json  # noqa: PLC0415

        with open(args.calibrate) as f:  # noqa: PTH123
            rep = json.load(f)
        sus = ", ".join(f"{g['name']} ({g['status']}: reads {g['reads_percent']:.1f} %, offset "
                        f"{g['offset_microstrain']:.1f} microstrain)"
                        for g in rep["gratings"] if g["status"].startswith("suspect"))
        print(f"jifem sense: calibration of {rep['samples']} samples -> {args.calibrate}: "
              + (f"suspect {sus}" if sus else "no suspect grating"), file=sys.stderr)
        for where in rep.get("not_calibrated_sections", []):
            print(f"jifem sense: warning: not calibrated: {where}", file=sys.stderr)
    return 0
