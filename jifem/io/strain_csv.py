"""Monitoring from files: a model file and a strain CSV -> displacements per sample (CSV).

The model file is read by :mod:`jifem.io.model_file` (docs/model-file.md). The strain CSV
has a header naming the model's gratings (any order; plus the reference column if the model names
one), one row per sample, separated by commas, semicolons or tabs (detected from the header, or
given). Columns carried to the output unchanged (labels, time) are named in the model
(``[strains] index_columns``) or by the caller; a leading column whose name starts with ``time``,
``sample`` or ``load`` is recognised as one. Lines starting with ``#`` are comments, and
``# unit = nm`` there overrides the model's unit; a UTF-8 byte-order mark is ignored.

Output CSV: ``sample`` (the input's ``sample`` column if it has one, else 0, 1, ...), the other
carried columns, then ``<node or point>.<dof>`` columns, mm and rad, global axes. With an
``uncertainty`` ("full": misplaced gratings and strain noise; "noise": the noise alone), a
``<node or point>.<dof>_std`` column per displacement column follows them, in the same order:
the standard deviation of that value under the paper's perturbation model (dx = 5 % of the
member length, dtheta = dbeta = 9 deg, 3 sigma noise = 5 %) from the sample's own strains
(:mod:`jifem.uncertainty.measured`).

A binary record (.npy, .npz, .h5) is read and an output of that extension written through
:mod:`jifem.io.strain_binary` with the same columns (docs/model-file.md, "Binary strain files").
"""

from __future__ import annotations

import contextlib
import csv
import difflib
import json
import math
import os
import secrets
import sys
import warnings
from typing import NamedTuple

import numpy as np

from jifem import names
from jifem.inverse.patterns import (PatternCache, group_patterns, jacobian_map, pattern_basis,
                                    reconstruct_missing)
from jifem.inverse.plan import make_plan
from jifem.io import checks
from jifem.io.model_file import (MonitorModel, check_unit, load_model, model_operator,
                                 output_columns)
from jifem.io.model_forward import model_pieces
from jifem.io.record_io import (check_record, model_error_setup, model_scale, record_columns,
                                record_status)
from jifem.io.schema import UNITS
from jifem.io.strain_binary import TableWriter, column_chunks, file_format, open_table
from jifem.sensors import wavelength_to_strain
from jifem.uncertainty import moments as error_model
from jifem.uncertainty.measured import check_uncertainty, measured_std
from jifem.uncertainty.perturbation import Perturbation, paper_perturbation
from jifem.uncertainty.readout import make_pieces, site_lengths
from jifem.uncertainty.calibration import ALPHA as CALIBRATION_ALPHA
from jifem.uncertainty.calibration import Installation
from jifem.uncertainty.calibration import calibrate as calibrate_record
from jifem.uncertainty.calibration import report as calibration_dict
from jifem.uncertainty.calibration import unobservable_blocks
from jifem.uncertainty.residuals import ALPHA, reading_variances, residual_check, site_jacobians

__all__ = ["DELIMITERS", "INDEX_PREFIXES", "MAX_MICROSTRAIN", "MIN_MICROSTRAIN",
           "StrainRangeWarning", "StrainColumns", "Chunk", "read_chunks", "chunk_strains",
           "apply_operator", "sample_rows", "write_rows", "check_delimiter", "strain_columns",
           "check_output", "MISSING", "check_drop", "missing_patterns", "apply_patterns",
           "reading_widths", "check_patterns", "MAX_EXCLUDED", "exclude_suspects", "checked_rows",
           "record_calibration", "calibration_report", "sense",
           "sample_std", "header_columns", "binary_columns", "binary_chunks",
           "write_binary_rows"]

#: What a NaN or empty strain cell does: refused (``"error"``) or the sample reconstructed without
#: that grating (``"reconstruct"``, docs/faults.md).
MISSING = ("error", "reconstruct")

#: Column separators a strain file may use, and their names (for ``delimiter``).
DELIMITERS = {",": "comma", ";": "semicolon", "\t": "tab"}
#: A leading column whose name starts with one of these is carried to the output, not read.
INDEX_PREFIXES = ("time", "sample", "load")
#: Beyond this |strain|, microstrain, a cell is implausible for a grating on a metal frame.
MAX_MICROSTRAIN = 2e4
#: Below this largest |strain| of a whole file, microstrain, the unit is likely wrong.
MIN_MICROSTRAIN = 0.1


class StrainRangeWarning(UserWarning):
    """Strains in a strain file that are implausible for their unit."""


class StrainColumns(NamedTuple):
    """Where the strain file's columns go.

    Attributes:
      delimiter: the column separator. header: column names, stripped.
      order: column of each grating, in site order. reference: column of the reference grating
        or None. index: columns carried to the output. sample: the carried column named
        ``sample`` (written as the output's first column) or None. absent: site indices of
        dropped gratings whose column the file does not have (their ``order`` entry is 0).
        sensors: column of each point sensor's readings (mm or rad), in the model's
        ``[[sensors]]`` order.
    """

    delimiter: str
    header: list
    order: list
    reference: int | None
    index: list
    sample: int | None
    absent: tuple = ()
    sensors: tuple = ()


def check_drop(model: MonitorModel, drop=()) -> tuple:
    """The gratings not read: the model's ``[strains] drop`` and ``drop`` (names, or one string
    of names separated by commas), in site order.

    Raises:
      ValueError: a name that is no grating of the model (with the nearest one).
    """
    if isinstance(drop, str):
        drop = [d for d in (c.strip() for c in drop.split(",")) if d]
    unknown = [d for d in drop if d not in model.names]
    if unknown:
        close = difflib.get_close_matches(unknown[0], model.names, n=1, cutoff=0.6)
        raise ValueError(f"--drop: {unknown} name(s) no grating of the model"
                         + (f"; did you mean {close[0]!r}?" if close else "")
                         + f" (its gratings are {list(model.names)})")
    gone = set(model.drop) | set(drop)
    return tuple(n for n in model.names if n in gone)


def check_delimiter(delimiter: str | None) -> str | None:
    """``delimiter`` as a character: ``","``, ``";"``, tab (``"\\t"``, ``"tab"``) or a name in
    :data:`DELIMITERS`; None (detect) passes through. Raises ValueError on any other."""
    if delimiter is None:
        return None
    names = {v: k for k, v in DELIMITERS.items()} | {"\\t": "\t", "tab": "\t"}
    d = names.get(delimiter, delimiter)
    if d not in DELIMITERS:
        raise ValueError(f"unknown delimiter {delimiter!r}; choose from ',', ';', 'tab'")
    return d


def _split(line: str, delimiter: str) -> list:
    return next(csv.reader([line], delimiter=delimiter))


def _header(fh):
    unit, line_no = None, 0
    for line in fh:
        line_no += 1
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            body = s[1:].strip()
            if body.replace(" ", "").startswith("unit="):
                unit = body.split("=", 1)[1].strip()
            continue
        return line, unit, line_no
    raise ValueError("strain file: no header row (one column per grating name)")


def _expected(model: MonitorModel) -> list:
    return (list(model.names) + ([model.reference] if model.reference else [])
            + list(model.sensor_names))


def strain_columns(line: str, model: MonitorModel, delimiter: str | None = None,
                   index_columns=(), drop=()) -> StrainColumns:
    """Read the header line of a strain file.

    Args:
      line: the header line. model: the parsed model file.
      delimiter: the separator, or None to take the one of :data:`DELIMITERS` that finds the most
        grating names (comma on a tie).
      index_columns: names of columns to carry to the output, besides the model's.
      drop: names of gratings not read (:func:`check_drop`): their columns may be left out.

    Raises:
      ValueError: a missing, unexpected or duplicate column, or an index column not in the header.
    """
    expected = _expected(model)
    if delimiter is None:
        delimiter = max(DELIMITERS, key=lambda d: (
            len({c.strip() for c in _split(line, d)} & set(expected)), d == ","))
    header = [h.strip() for h in _split(line, delimiter)]
    hint = ""
    if set(header) == {line.strip()} and any(d in line for d in DELIMITERS):
        hint = "; is the delimiter right (--delimiter)?"
    return header_columns(header, model, index_columns, drop, delimiter=delimiter,
                          how=f"; columns are separated by {DELIMITERS[delimiter]}s){hint}")


def header_columns(header: list, model: MonitorModel, index_columns=(), drop=(), *,
                   what: str = "strain file", delimiter: str = ",",
                   how: str = ")", leading: bool = True) -> StrainColumns:
    """:func:`strain_columns` of a header given as its column names (a CSV's, or a binary
    file's arrays, :mod:`jifem.io.strain_binary`); ``what`` names the file in the errors,
    ``how`` ends the missing-column message (the CSV's separator). A column named ``time...``,
    ``sample...`` or ``load...`` is carried to the output if it leads the header (``leading``,
    a CSV) or wherever it is (a binary file, whose arrays have no fixed order)."""
    expected = _expected(model)
    wanted = list(model.index_columns) + [c for c in index_columns
                                          if c not in model.index_columns]
    absent = [c for c in wanted if c not in header]
    if absent:
        raise ValueError(f"{what}: index column(s) {absent} are not in the header "
                         f"{header}")
    for h in header[:1] if leading else header:
        if h not in expected and h not in wanted and h.lower().startswith(INDEX_PREFIXES):
            wanted.insert(0, h)
    missing = [n for n in expected if n not in header and n not in drop]
    extra = [h for h in header if h not in expected and h not in wanted]
    if missing:
        raise ValueError(f"{what}: missing column(s) {missing}"
                         + (f", unexpected column(s) {extra}" if extra else "")
                         + f" (the model's gratings are {list(model.names)}"
                         + (f", its sensors {list(model.sensor_names)}" if model.sensor_names
                            else "") + how)
    if extra:
        raise ValueError(f"{what}: unexpected column(s) {extra}; the columns must be the "
                         f"model's grating names {list(model.names)}, and label or time columns "
                         "named in [strains] index_columns or by --index-column")
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise ValueError(f"{what}: duplicate column(s) {dup}")
    index = sorted((header.index(c) for c in wanted), key=lambda i: header[i].lower() != "sample")
    sample = index[0] if index and header[index[0]].lower() == "sample" else None
    return StrainColumns(delimiter=delimiter, header=header,
                         order=[header.index(n) if n in header else 0 for n in model.names],
                         reference=header.index(model.reference) if model.reference else None,
                         index=index, sample=sample,
                         absent=tuple(i for i, n in enumerate(model.names) if n not in header),
                         sensors=tuple(header.index(n) for n in model.sensor_names))


def _to_strain(values, ref, unit, model):
    if unit == "nm":
        if model.wavelength0 is None:
            raise ValueError("strain file in nm: the model's gratings need 'wavelength0' (nm)")
        return np.asarray(wavelength_to_strain(values, model.wavelength0, ref, model.reference0))
    return values * UNITS[unit]


def _progress(done, total, stream):
    if total <= 0:
        return
    frac = min(done / total, 1.0)
    n = int(30 * frac)
    stream.write(f"\r[{'#' * n}{'.' * (30 - n)}] {done}/{total} samples")
    stream.flush()


def check_output(out_path, inputs) -> str:
    """The folder of ``out_path``, after checking that writing there loses nothing.

    Args:
      out_path: the output file. inputs: (what, path) of each input file.

    Raises:
      ValueError: the output is one of the inputs (also through a symbolic or hard link), a
        folder, or in a folder that does not exist.
    """
    out = os.path.realpath(out_path)
    for what, p in inputs:
        same = os.path.realpath(p) == out or (
            os.path.exists(out) and os.path.exists(p) and os.path.samefile(p, out))
        if same:
            raise ValueError(f"the output {os.fspath(out_path)!r} is the {what} "
                             f"{os.fspath(p)!r}: writing it would destroy the input; choose "
                             "another output file")
    if os.path.isdir(out):
        raise ValueError(f"the output {os.fspath(out_path)!r} is a folder; give a file name")
    folder = os.path.dirname(out)
    if not os.path.isdir(folder):
        raise ValueError(f"the output folder {os.path.dirname(os.path.abspath(out_path))!r} does "
                         "not exist; create it first")
    return folder


def _temporary(out_path, folder):
    """A new hidden file beside the output, created with the user's umask (not 0600)."""
    base = os.path.basename(os.fspath(out_path))
    while True:
        tmp = os.path.join(folder, f".{base}.{secrets.token_hex(4)}.tmp")
        try:
            return tmp, os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        except PermissionError:
            raise ValueError(f"cannot write in the output folder {folder!r}: permission "
                             "denied") from None


class _Range(NamedTuple):
    """Running plausibility record: cells beyond the limit, the first of them, the largest |strain|,
    the lowest and highest strain; samples beyond the small-deflection range, the first of them."""

    n_over: int = 0
    first: str = ""
    largest: float = 0.0
    lowest: float = math.inf
    highest: float = -math.inf
    n_large: int = 0
    large: str = ""


def _check_range(eps, a, cols, block, unit, max_micro, strict, rec: _Range) -> _Range:
    over = np.abs(eps) > max_micro * 1e-6  # False on NaN (not read)
    read = eps[np.isfinite(eps)]
    largest = max(rec.largest, float(np.max(np.abs(read), initial=0.0)))
    rec = rec._replace(lowest=min(rec.lowest, float(np.min(read, initial=math.inf))),
                       highest=max(rec.highest, float(np.max(read, initial=-math.inf))))
    if not over.any():
        return rec._replace(largest=largest)
    k, j = np.argwhere(over)[0]
    col = cols.header[cols.order[j]]
    value = f"{a[k, cols.order[j]]:.6g} {unit}"
    if unit != "microstrain":
        value += f" = {eps[k, j] * 1e6:.4g} microstrain"
    where = (f"{block.place} {block.lines[k]}, column {col!r}: {value} is beyond the plausible "
             f"range (|strain| <= {max_micro:g} microstrain); is the unit right?")
    if strict:
        raise ValueError(where + " (refused by --strict)")
    return rec._replace(n_over=rec.n_over + int(over.sum()), first=rec.first or where,
                        largest=largest)


def _record_scale(model, Gall, uncertainty, perturbation, systematic_scale, columns, summary):
    """kappa (n_out,) of a record's band (:func:`sense`'s ``systematic_scale``), and what was
    applied into ``summary``."""
    info = None
    kappa = np.ones(Gall.shape[0])
    if uncertainty == "full":
        if systematic_scale == "auto":
            ms = model_scale(model, Gall, perturbation)
            kappa, why, draws = ms.kappa, ms.why, ms.draws
        elif systematic_scale == "off":
            why, draws = "kappa 1: switched off (first-order systematic part)", 0
        else:
            k = float(systematic_scale)
            if not k >= 1.0:
                raise ValueError(f"systematic_scale must be 'auto', 'off' or a number >= 1, got "
                                 f"{systematic_scale!r}")
            kappa, why, draws = np.full(Gall.shape[0], k), f"kappa {k:g} given", 0
        info = {"applied": bool(np.any(kappa != 1.0)), "draws": int(draws), "why": why,
                "kappa": {n: float(k) for n, k in zip(columns, kappa)}}
    if summary is not None:
        summary["systematic_scale"] = info
    return kappa


def sense(model_path, strains_path, out_path, chunk: int = 4096,
          progress: bool | None = None, stream=None, *, delimiter: str | None = None,
          index_columns=(), strict: bool = False,
          max_microstrain: float = MAX_MICROSTRAIN, uncertainty: str | None = None,
          perturbation: Perturbation | None = None, drop=(), missing: str = "error",
          check: float | None = None, exclude_suspect: bool = False,
          calibrate: str | None = None, calibrate_alpha: float = CALIBRATION_ALPHA,
          record: str | None = None, prior: str = names.DEFAULT_PRIOR,
          systematic_scale: str | float = "auto", summary: dict | None = None) -> int:
    """Reconstruct every sample of a strain CSV and write the displacements CSV.

    The file is processed in chunks of ``chunk`` rows with one fixed operator G. The output goes
    to a temporary file beside it that is renamed at the end: on any error no (partial) output is
    left, and the inputs are never written.

    Args:
      model_path: TOML/JSON model file. strains_path: CSV, or a binary record by its extension
        (.npy, .npz, .h5: :mod:`jifem.io.strain_binary`, the same columns). out_path: output
        (not an input), CSV or binary by its extension, the same columns.
      chunk: rows per chunk (and samples per block of ``record``'s filter).
      progress: show a text bar on ``stream`` (default stderr) when the file has more than one
        chunk (None) or always (True) / never (False).
      delimiter: ``","``, ``";"`` or tab; default detected from the header.
      index_columns: names of columns carried to the output, besides the model's.
      strict: refuse (ValueError) instead of warn on implausible strains.
      max_microstrain: the plausible limit of |strain|, microstrain.
      uncertainty: None (no std columns: the output is as without it), "full" or "noise": a
        ``<column>_std`` column per displacement column (:func:`sample_std`).
      perturbation: the perturbation model of the std columns (default the paper's,
        :func:`jifem.uncertainty.perturbation.paper_perturbation`).
      drop: gratings not read (names, or names separated by commas), besides the model's
        ``[strains] drop``: every sample is reconstructed without them (their columns may be
        left out of the file).
      missing: ``"error"`` (a NaN or empty cell is refused) or ``"reconstruct"``: each sample
        is reconstructed without its gratings not read, through the operator of its pattern
        (:mod:`jifem.inverse.patterns`, built once per pattern), and a ``status`` column is
        written last: ``ok``, ``without <names;...>`` or ``unobservable: ...`` (NaN outputs and
        std).
      check: None (no check) or the false-alarm rate alpha per sample, in (0, 1): the residual
        test of every section with more gratings than parameters
        (:mod:`jifem.uncertainty.residuals`, against the perturbation model's covariance), and
        three last columns: ``status`` (``ok``, ``fault``, ``excluded``, ``unchecked``: no
        section with spare readings, or as with ``missing``), ``suspect`` (the grating whose
        exclusion explains the residual best, on flagged samples) and ``p_value`` (the smallest
        section p-value).
      exclude_suspect: with ``check``, reconstruct a flagged sample without its suspect, and
        without the next one while it is still flagged (up to :data:`MAX_EXCLUDED`;
        :func:`exclude_suspects`): status ``excluded``, the suspect column naming them
        (``fault`` where the first would leave a section unobservable).
      calibrate: None or the path of a calibration report (JSON) to write: every grating's
        gain and offset over the file's complete samples (the file is the record;
        :func:`jifem.uncertainty.calibration.calibrate`, against the reading variances of the
        perturbation model: the noise per sample, and the misplacement of one installation,
        the same in every sample, :func:`record_calibration`), ``reads_percent`` and a status (``ok``, ``suspect gain``,
        ``suspect offset``, ``not calibrated``; :func:`calibration_report`). The outputs are
        written as without it.
      calibrate_alpha: the report's significance (at most this chance of any sound grating
        flagged).
      record: None (each sample on its own), "smooth" or "filter": the whole record through
        the smoother or the on-line filter (:func:`jifem.io.record_io.record_columns`; the std
        columns are then its posterior stds). prior: the record's prior, "rw" or "irw".
        With ``missing="reconstruct"`` a missing reading is skipped in that sample (the
        status column as below); not with ``drop``, ``check``, ``calibrate`` or ``[[sensors]]``.
      systematic_scale: the band's model part of ``record`` with ``uncertainty="full"``:
        ``"auto"`` (kappa from the model file's forward frame and ``[[loads]]``,
        :func:`jifem.io.record_io.model_scale`; 1 without them), ``"off"`` (1: the first-order
        systematic part), or a number (the factor on every output's systematic std).
      summary: a dict that, when given, receives ``"systematic_scale"``: what was applied
        (``kappa`` per output column, ``applied``, ``draws``, ``why``; ``None`` where no band's
        model part applies).

    Returns:
      The number of samples written.

    Warns:
      StrainRangeWarning: on cells beyond ``max_microstrain`` (naming the first by line and
        column), or a file whose largest |strain| is below 0.1 microstrain.

    Raises:
      ValueError: naming the file, row or column at fault (missing/extra column, non-numeric cell,
        unknown unit, unsolvable layout, output equal to an input or in a missing folder, a
        dropped grating the model does not have, or drops that leave a section unobservable;
        with ``calibrate``: no section with a spare reading, fewer than 3 complete samples);
        FileNotFoundError.
    """
    if missing not in MISSING:
        raise ValueError(f"unknown missing {missing!r}; choose from {MISSING}")
    if check is not None and not 0.0 < check < 1.0:
        raise ValueError(f"the check's false-alarm rate must lie in (0, 1), got {check}")
    if exclude_suspect and check is None:
        raise ValueError("exclude_suspect needs check (the false-alarm rate, e.g. 0.05)")
    stream = stream or sys.stderr
    delimiter = check_delimiter(delimiter)
    folder = check_output(out_path, [("model file", model_path), ("strain file", strains_path)])
    model = load_model(model_path)
    dropped = check_drop(model, drop)
    op = model_operator(model)
    G = np.asarray(op.G)
    Gp = np.asarray(op.G_points).reshape(-1, G.shape[1])
    Gall = np.concatenate([G, Gp])  # (n_out, n_sites)
    record = None if record is None else check_record(record)
    if record and (dropped or check is not None or calibrate is not None
                   or model.sensors is not None):
        raise ValueError(f"--{record} takes neither drop, check, calibrate nor [[sensors]] (of "
                         f"{os.fspath(model_path)!r}) yet: a missing reading is handled per "
                         "sample with missing='reconstruct' (docs/records.md)")
    std = None if uncertainty is None or record else sample_std(model, Gall, uncertainty,
                                                                 perturbation)
    patterns = widths = None
    if calibrate is not None:
        check_output(calibrate, [("model file", model_path), ("strain file", strains_path),
                                 ("output", out_path)])
        if not 0.0 < calibrate_alpha < 1.0:
            raise ValueError("the calibration's significance must lie in (0, 1), got "
                             f"{calibrate_alpha}")
    if not record and (dropped or missing == "reconstruct" or check is not None
                       or calibrate is not None):
        if model.sensors is not None:
            raise ValueError(f"{os.fspath(model_path)!r} has [[sensors]]: gratings not read "
                             "(drop, missing) and the residual check are not yet available "
                             "beside displacement and rotation sensors (docs/sensor-kinds.md)")
        patterns = missing_patterns(model, Gall, dropped)
    if check is not None or calibrate is not None:
        widths = reading_widths(model, perturbation)
    complete = []  # the complete samples of a calibration
    if calibrate is not None:
        cal_missing = patterns.dropped
        unobs = unobservable_blocks(patterns.basis, cal_missing)
        if len(unobs) == len(patterns.basis.blocks):
            raise ValueError(f"{os.fspath(model_path)!r} cannot be calibrated: no section has a "
                             "spare reading (" + "; ".join(unobs) + "); a calibration predicts "
                             "each grating from the others of its section")
    fmt_in, fmt_out = file_format(strains_path), file_format(out_path)
    total = 0
    if fmt_in == "csv":
        with open(strains_path, newline="", encoding="utf-8-sig") as fh:
            try:
                total = sum(1 for line in fh
                            if line.strip() and not line.lstrip().startswith("#")) - 1
            except UnicodeDecodeError as err:
                raise ValueError(f"strain file {os.fspath(strains_path)!r} is not UTF-8 text "
                                 f"({err}); save it as CSV UTF-8") from None
    elif not os.path.exists(strains_path):
        raise FileNotFoundError(f"strain file {os.fspath(strains_path)!r} does not exist")
    tmp, fd = _temporary(out_path, folder)
    n_done, bar, rec = 0, False, _Range()
    span = float(np.linalg.norm(np.ptp(np.asarray(model.frame.nodes, float), axis=0)))
    large_on = "large-deflection" not in model.checks_off
    try:
        with contextlib.ExitStack() as stack:
            if fmt_out == "csv":
                out = stack.enter_context(os.fdopen(fd, "w", newline=""))
            else:  # the binary writer writes the temporary file itself, at the end
                os.close(fd)
            if fmt_in == "csv":
                fh = stack.enter_context(open(strains_path, newline="",  # noqa: SIM115
                                              encoding="utf-8-sig"))
                line, unit, line_no = _header(fh)
                cols = strain_columns(line, model, delimiter, index_columns, dropped)
                blocks = read_chunks(fh, cols, line_no, chunk, missing)
            else:
                table = open_table(strains_path)
                stack.callback(table.close)
                unit, total = table.unit, table.rows
                cols = binary_columns(table, strains_path, model, index_columns, dropped)
                blocks = binary_chunks(table, cols, strains_path, chunk, missing)
            unit = check_unit(unit or model.unit)
            show = progress if progress is not None else total > chunk
            header = ((["sample"] if cols.sample is None else [])
                      + [cols.header[i] for i in cols.index] + output_columns(model)
                      + ([] if uncertainty is None else [f"{c}_std"
                                                         for c in output_columns(model)])
                      + (["status"] if missing == "reconstruct" or check is not None else [])
                      + (["suspect", "p_value"] if check is not None else []))
            if fmt_out == "csv":
                w = csv.writer(out)
                w.writerow(header)

                def emit(u, block, n_done, extra):
                    return write_rows(w, u, block, cols, n_done, extra)
            else:  # the writer spools the numbers beside the output and writes it at the end
                bw = TableWriter(tmp, fmt_out, folder)
                stack.callback(bw.discard)

                def emit(u, block, n_done, extra):
                    return write_binary_rows(bw, header, u, block, cols, n_done, extra)
            rows = None
            if record:  # the smoother reads the whole record before it writes a sample
                blocks, parts = list(blocks), []
                for b in blocks:
                    e, rec = chunk_strains(b, cols, unit, model, max_microstrain, strict, rec)
                    parts.append(e)
                eps_all = np.concatenate(parts) if parts else np.zeros((0, len(model.names)))
                kappa = _record_scale(model, Gall, uncertainty, perturbation,
                                      systematic_scale, output_columns(model), summary)
                u_all = record_columns(model, Gall, eps_all, record, uncertainty, perturbation,
                                       prior, block=chunk, scale=kappa)
                cuts = np.cumsum([len(p) for p in parts])[:-1]
                rows = iter(zip(np.split(u_all, cuts), np.split(eps_all, cuts)))
            for chunk_ in blocks:
                if rows is not None:  # the record's rows, computed above
                    u, e = next(rows)
                    extra = None if missing != "reconstruct" else record_status(e, model.names)
                else:
                    eps, rec = chunk_strains(chunk_, cols, unit, model, max_microstrain, strict,
                                             rec)
                    if calibrate is not None:
                        complete.append(eps[np.all(np.isfinite(eps) | patterns.dropped, axis=1)])
                    u, extra = sample_rows(eps, Gall, std, patterns, model.names, missing,
                                           check, widths, exclude_suspect, perturbation)
                if large_on:
                    rec = _check_deflection(u[:, :Gall.shape[0]], chunk_, output_columns(model),
                                            span, strict, rec)
                n_done = emit(u, chunk_, n_done, extra)
                if show and len(chunk_.lines) == chunk:  # a full chunk (the last: below)
                    _progress(n_done, total, stream)
                    bar = True
            low = _too_small(rec, unit) or _wavelength_like(rec, unit, model)
            if low and strict:
                raise ValueError(low + " (refused by --strict)")
            if show:
                _progress(n_done, total, stream)
                bar = True
            if fmt_out != "csv":
                bw.close(header)
        if calibrate is not None:
            rep = calibration_report(patterns, np.concatenate(complete), widths, model.names,
                                     calibrate_alpha, perturbation)
            with open(calibrate, "w") as fr:  # noqa: PTH123
                json.dump(rep, fr, indent=1)
                fr.write("\n")
        try:
            os.replace(tmp, out_path)
        except OSError as err:
            raise ValueError(f"cannot write the output {os.fspath(out_path)!r}: "
                             f"{err.strerror or err}") from None
    except BaseException:
        if bar:
            stream.write("\n")
            stream.flush()
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    if bar:
        stream.write("\n")
        stream.flush()
    if rec.n_over:
        more = f" ({rec.n_over - 1} more cell(s) beyond it)" if rec.n_over > 1 else ""
        warnings.warn(rec.first + more, StrainRangeWarning, stacklevel=2)
    if low:
        warnings.warn(low, StrainRangeWarning, stacklevel=2)
    if rec.large:
        warnings.warn(_large_message(rec), StrainRangeWarning, stacklevel=2)
    return n_done


def _wavelength_like(rec: _Range, unit: str, model: MonitorModel) -> str:
    """Check "wavelength-strains" (jifem.io.checks) of a whole file, as a message or ""."""
    if (unit != "microstrain" or "wavelength-strains" in model.checks_off
            or not checks.wavelength_like(rec.lowest * 1e6, rec.highest * 1e6)):
        return ""
    lo, hi = checks.WAVELENGTH_LIKE_MICROSTRAIN
    return (f"strain file: every strain lies between {rec.lowest * 1e6:.6g} and "
            f"{rec.highest * 1e6:.6g} microstrain (all within {lo:g} to {hi:g}): these look like "
            "Bragg wavelengths in nm; for a file of wavelengths give [strains] unit = \"nm\" "
            "and each grating's wavelength0 (or '# unit = nm' in the file); if they are "
            "strains, silence the check with [checks] off = [\"wavelength-strains\"] "
            "(docs/checks.md)")


def _check_deflection(u, block: Chunk, names: list, span: float, strict: bool,
                      rec: _Range) -> _Range:
    """Check "large-deflection" (jifem.io.checks) of a block of outputs (n_rows, n_out): the
    first sample beyond the small-deflection range (refused when strict) and how many, in the
    plausibility record."""
    msg, n = checks.large_deflection(u, span, np.arange(u.shape[1]) % 6,
                                     lambda k, j: f"{block.place} {block.lines[k]}: {names[j]}")
    if msg and strict:
        raise ValueError(msg + " (refused by --strict)")
    return rec._replace(n_large=rec.n_large + n, large=rec.large or msg)


def _large_message(rec: _Range) -> str:
    more = f"{rec.n_large - 1} more sample(s) beyond it; " if rec.n_large > 1 else ""
    return (rec.large + f" ({more}silence with [checks] off = [\"large-deflection\"], "
            "docs/checks.md)") if rec.large else ""


def _too_small(rec: _Range, unit: str) -> str:
    if not 0.0 < rec.largest < MIN_MICROSTRAIN * 1e-6:
        return ""
    return (f"strain file: the largest |strain| is {rec.largest * 1e6:.3g} microstrain (read as "
            f"{unit!r}), below {MIN_MICROSTRAIN:g} microstrain; is the unit right?")


def _cell(cell: str, line_no: int, column: str, delimiter: str, blank: bool = False) -> float:
    try:
        v = float(cell)
    except ValueError:
        v = math.nan
    if not math.isfinite(v):
        if blank and cell.strip().lower() in ("", "nan"):  # not read
            return math.nan
        hint = ""
        if delimiter != "," and "," in cell:
            hint = " (a decimal comma? write decimal points)"
        if not blank and cell.strip().lower() in ("", "nan"):
            hint += " (a grating not read? --missing reconstruct reconstructs without it)"
        raise ValueError(f"strain file line {line_no}, column {column!r}: {cell!r} is not a "
                         f"finite number{hint}")
    return v


def sample_std(model: MonitorModel, G, uncertainty: str = "full",
               perturbation: Perturbation | None = None):
    """The standard deviations of a model's outputs as a function of a batch of strains.

    Args:
      model: the parsed model file. G: (n_out, n_sites + n_sensors) its operator (nodes, then
        points; the point sensors' columns after the gratings', their noise their sigma).
      uncertainty: "full" or "noise" (:mod:`jifem.uncertainty.measured`).
      perturbation: default the paper's (dx = 5 % of the length of the member's piece each grating
        lies on, 9 deg, 9 deg, 3 sigma = 5 %).

    Returns:
      A function (n_rows, n_sites + n_sensors) readings -> (n_rows, n_out) numpy std, mm and
      rad; its optional ``G`` and ``K`` replace the model's operator and strain Jacobian map
      (those of a pattern of gratings not read: :func:`jifem.inverse.patterns.jacobian_map`).

    Raises:
      ValueError: on an unknown uncertainty.
    """
    check_uncertainty(uncertainty)
    perturbation = paper_perturbation() if perturbation is None else perturbation
    _, K, widths = model_error_setup(model, perturbation)

    sigma = None if model.sensors is None else model.sensors.sigma

    def std(eps, G=G, K=K):
        return np.asarray(measured_std(G, K, eps, widths, perturbation, uncertainty, sigma))

    return std


class Chunk(NamedTuple):
    """A block of samples read from a strain file (:func:`read_chunks`, :func:`binary_chunks`).

    Attributes:
      values: (n_rows, n_columns) the numeric cells (0 in index columns), file units.
      labels: per index column, its (n_rows,) cells (text from a CSV; a binary file's dtype).
      lines: per row, its line number (a CSV) or row index from 0 (a binary file).
      place: how a row is named in messages, before its number ("strain file line").
    """

    values: np.ndarray
    labels: list
    lines: list
    place: str = "strain file line"


def read_chunks(fh, cols: StrainColumns, line_no: int, chunk: int, missing: str = "error"):
    """The reader of :func:`sense`: yield :class:`Chunk` s of at most ``chunk`` samples from an
    open strain CSV after its header (``line_no``: the header's line), skipping blank and ``#``
    lines. With ``missing="reconstruct"`` an empty or ``nan`` cell is read as NaN (not read).

    Raises:
      ValueError: a row with another number of cells than the header, a non-numeric cell
        (naming the line and column).
    """
    blank = missing == "reconstruct"
    numeric = [c for c in range(len(cols.header)) if c not in cols.index]
    rows, labels, lines = [], [], []

    def done():
        return Chunk(np.asarray(rows, float), [np.asarray(c, str) for c in zip(*labels)]
                     if labels and cols.index else [], lines)

    for line in fh:
        line_no += 1
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        cells = _split(line, cols.delimiter)
        if len(cells) != len(cols.header):
            raise ValueError(f"strain file line {line_no}: {len(cells)} cells, the header "
                             f"has {len(cols.header)}")
        vals = [0.0] * len(cells)
        for c in numeric:
            vals[c] = _cell(cells[c], line_no, cols.header[c], cols.delimiter, blank)
        rows.append(vals)
        labels.append([cells[i].strip() for i in cols.index])
        lines.append(line_no)
        if len(rows) == chunk:
            yield done()
            rows, labels, lines = [], [], []
    if rows:
        yield done()


def chunk_strains(block: Chunk, cols: StrainColumns, unit: str, model: MonitorModel,
                  max_micro: float, strict: bool, rec: _Range) -> tuple[np.ndarray, _Range]:
    """(n_rows, n_sites + n_sensors) readings of a chunk: the strains (mm/mm) in the model's
    grating order (temperature compensated, wavelengths converted), then the point sensors'
    readings as written (mm, rad); and the plausibility record (of the strains) updated."""
    a = block.values
    ref = None if cols.reference is None else a[:, cols.reference]
    eps = _to_strain(a[:, cols.order], ref, unit, model)
    if cols.absent:
        eps[:, list(cols.absent)] = np.nan
    rec = _check_range(eps, a, cols, block, unit, max_micro, strict, rec)
    if cols.sensors:
        eps = np.concatenate([eps, a[:, list(cols.sensors)]], axis=1)
    return eps, rec


def apply_operator(eps: np.ndarray, Gall: np.ndarray, std=None) -> np.ndarray:
    """The operator application of :func:`sense`: (n_rows, n_out) outputs G eps, mm and rad,
    and with ``std`` (:func:`sample_std`) the (n_rows, n_out) std columns after them."""
    u = eps @ Gall.T
    if std is not None:
        u = np.concatenate([u, std(eps)], axis=1)
    return u


def sample_rows(eps, Gall, std, patterns, names, missing, check, widths, exclude_suspect,
                perturbation):
    """One chunk of :func:`sense`, each sample on its own: (u, extra) with u the (n_rows, n_out
    [+ n_out std]) outputs and extra the last columns per row (status [, suspect, p_value]) or
    None. eps (n_rows, n_sites) strains, mm/mm (NaN: not read); std whether the std columns
    follow (in the outputs' units, mm and rad); widths (n_sites, 3) the misplacement's
    half-widths (mm along the member, rad about it and of the angle)."""
    if patterns is None:
        return apply_operator(eps, Gall, std), None
    if check is not None:
        return checked_rows(patterns, eps, std, names, widths, check, exclude_suspect,
                            perturbation)
    u, status = apply_patterns(patterns, eps, std, names)
    return u, None if missing != "reconstruct" else [[s] for s in status]


def missing_patterns(model: MonitorModel, Gall: np.ndarray, dropped=()) -> PatternCache:
    """The :class:`~jifem.inverse.patterns.PatternCache` of a model's operator ``Gall`` (n_out,
    n_sites), with the gratings ``dropped`` (names) missing in every pattern (``cache.dropped``,
    bool per site).

    Raises:
      ValueError: the model without ``dropped`` leaves a section unobservable (naming it).
    """
    plan = make_plan(model.frame, model.sites, model.forms, elements=model.elements,
                     points=model.points, solve=model.solve)
    cache = PatternCache(pattern_basis(plan, model.frame, model.sites, Gall),
                         np.isin(np.asarray(model.names), list(dropped)))
    if dropped:
        op = cache.get(cache.dropped)
        if not op.ok:
            raise ValueError(f"dropping {list(dropped)} leaves the layout {op.why} (a model "
                             "needs at least as many independent gratings per section as its "
                             "form's parameters)")
    return cache


def apply_patterns(cache: PatternCache, eps: np.ndarray, std, names) -> tuple:
    """:func:`apply_operator` per pattern of gratings not read (NaN cells and ``cache.dropped``):
    ``eps`` (n_rows, n_sites) strains, mm/mm; ``std`` the :func:`sample_std` function or None.

    Returns:
      (u (n_rows, n_out [+ n_out std]), status: per row ``ok``, ``without <names;...>`` (the
      gratings not read besides the dropped ones) or the pattern's ``unobservable: ...``).
    """
    eps = np.where(cache.dropped, np.nan, eps)

    def apply(e, op):
        s = None if std is None else (lambda x: std(x, op.G, jacobian_map(cache.basis, op.P)))
        return apply_operator(e, op.G, s)

    u, why, miss = reconstruct_missing(cache, eps, apply)
    extra = miss & ~cache.dropped
    status = np.where(why != "", why, "ok").astype(object)
    for k in np.flatnonzero(extra.any(axis=1) & (why == "")):
        status[k] = "without " + ";".join(np.asarray(names)[extra[k]])
    return u, status


def reading_widths(model: MonitorModel, perturbation: Perturbation | None = None):
    """(n_sites, 3) half-widths of each grating's misplacement under ``perturbation`` (default
    the paper's): dx a fraction of the length of the piece it lies on, dtheta, dbeta."""
    perturbation = paper_perturbation() if perturbation is None else perturbation
    lengths = site_lengths(model.sites, make_pieces(model_pieces(model)))
    return error_model.half_widths(perturbation, lengths, len(model.names))


def check_patterns(cache: PatternCache, eps: np.ndarray, widths, alpha: float = ALPHA,
                   perturbation: Perturbation | None = None) -> tuple:
    """The residual test (:func:`jifem.uncertainty.residuals.residual_check`) of a batch of
    samples, pattern by pattern of gratings not read (NaN cells and ``cache.dropped``).

    Args:
      cache: the layout's :class:`~jifem.inverse.patterns.PatternCache`. eps: (n, n_sites)
        mm/mm, NaN where not read. widths: :func:`reading_widths`. alpha: false alarms per sample.
      perturbation: the error model (default the paper's).

    Returns:
      (fault (n,) bool, suspect (n,) int site or -1, p_min (n,) smallest p-value or NaN,
      tested (n,) bool: a section had spare readings).
    """
    perturbation = paper_perturbation() if perturbation is None else perturbation
    eps = np.where(cache.dropped, np.nan, np.asarray(eps, float))
    missing = ~np.isfinite(eps)
    eps = np.where(missing, 0.0, eps)
    n = eps.shape[0]
    fault, suspect = np.zeros(n, bool), np.full(n, -1)
    p_min, tested = np.full(n, np.nan), np.zeros(n, bool)
    patterns, inverse = group_patterns(missing)
    for k, pat in enumerate(patterns):
        rows = np.flatnonzero(inverse == k)
        op = cache.get(pat)
        if not op.ok:
            continue
        v = reading_variances(cache.basis, op.P, eps[rows], widths, perturbation)
        chk = residual_check(cache.basis, eps[rows], v, alpha, pat,
                             float(perturbation.temperature_sigma))
        fault[rows], suspect[rows] = chk.fault, chk.suspect
        p_min[rows], tested[rows] = chk.p_min, chk.tested
    return fault, suspect, p_min, tested


#: Most suspects :func:`exclude_suspects` takes out of one sample.
MAX_EXCLUDED = 3


def exclude_suspects(cache: PatternCache, eps: np.ndarray, widths, alpha: float = ALPHA,
                     perturbation: Perturbation | None = None,
                     max_excluded: int = MAX_EXCLUDED, calibration=None) -> tuple:
    """The flagged samples' strains without their suspects (NaN), one suspect at a time: a
    sample still flagged after its first suspect is gone (a fault the first w-test misnamed, or
    a second fault) loses its next suspect, up to ``max_excluded``, as long as every section
    stays observable. ``eps``: (n, n_sites) strains, mm/mm; ``widths``: the misplacement
    half-widths (:func:`reading_widths`: mm, rad, rad). With ``calibration`` (the
    :class:`~jifem.uncertainty.calibration.Calibration` of a record of the same installation,
    :func:`record_calibration`) its suspects (status 1-3) are left out of every sample first
    (a persistent fault, which the record names better than one sample can), and the check
    runs on what remains (a fault the record missed).

    Returns:
      (eps with NaN where excluded, excluded (n, n_sites) bool (the calibration's suspects
      included), and the first check's :func:`check_patterns` tuple (fault, suspect, p_min,
      tested), of the samples without the calibration's suspects).
    """
    out = np.where(cache.dropped, np.nan, np.asarray(eps, float))
    excluded = np.zeros(out.shape, bool)
    if calibration is not None:
        excluded[:] = np.isin(calibration.status, (1, 2, 3)) & ~cache.dropped
        out[:, excluded[0]] = np.nan
    first = check_patterns(cache, out, widths, alpha, perturbation)
    rows, sus = np.flatnonzero(first[0]), first[1][first[0]]
    for _ in range(max_excluded):
        if not rows.size:
            break
        trial = out[rows].copy()
        trial[np.arange(rows.size), sus] = np.nan
        ok = np.asarray([cache.get(~np.isfinite(t)).ok for t in trial], bool)
        rows, sus, trial = rows[ok], sus[ok], trial[ok]
        out[rows] = trial
        excluded[rows, sus] = True
        fault, suspect, _, _ = check_patterns(cache, trial, widths, alpha, perturbation)
        rows, sus = rows[fault], suspect[fault]
    return out, excluded, first


def record_calibration(cache: PatternCache, record: np.ndarray, widths,
                       alpha: float = CALIBRATION_ALPHA,
                       perturbation: Perturbation | None = None, scatter: str = "noise", **kw):
    """The :class:`~jifem.uncertainty.calibration.Calibration` of a record
    (:func:`jifem.uncertainty.calibration.calibrate`): its samples (n, n_sites) mm/mm, complete
    but for ``cache.dropped``, against the reading variances of the perturbation model (default
    the paper's) from each sample's own fit; ``kw`` go to ``calibrate``.

    ``scatter`` is what varies from sample to sample: ``"noise"`` (default: a record of one
    installation, whose misplaced gratings are the same in every sample: the strain noise
    varies, and the misplacement and gauge-factor errors of the perturbation model are its
    systematic part, :class:`~jifem.uncertainty.calibration.Installation`, whose variance in
    each gain and offset the tests allow for) or ``"full"`` (misplacement and noise drawn
    afresh per sample, as in a Monte-Carlo study: all of it scatter).

    Raises:
      ValueError: no section with a spare reading, fewer than 3 complete samples, an unknown
        scatter.
    """
    if scatter not in ("noise", "full"):
        raise ValueError(f"unknown scatter {scatter!r}; choose from ('noise', 'full')")
    perturbation = paper_perturbation() if perturbation is None else perturbation
    eps = np.where(cache.dropped, 0.0, np.asarray(record, float))
    op = cache.get(cache.dropped)
    if scatter == "full" or not len(eps):
        v = reading_variances(cache.basis, op.P, eps, widths, perturbation) if len(eps) else None
        return calibrate_record(cache.basis, eps, v, alpha, missing=cache.dropped, **kw)
    noise = perturbation._replace(gauge_sigma=0.0)  # the gauge error is the installation's
    v = reading_variances(cache.basis, op.P, eps, np.zeros_like(np.asarray(widths)), noise)
    inst = Installation(jac=site_jacobians(cache.basis, op.P, eps), eps=eps,
                        var_d=error_model.misplacement_variances(widths),
                        gauge_var=float(perturbation.gauge_sigma) ** 2,
                        L=np.zeros((len(widths), len(widths))))
    return calibrate_record(cache.basis, eps, v, alpha, missing=cache.dropped, installation=inst,
                            **kw)


def calibration_report(cache: PatternCache, record: np.ndarray, widths, names,
                       alpha: float = CALIBRATION_ALPHA,
                       perturbation: Perturbation | None = None, scatter: str = "noise",
                       **kw) -> dict:
    """:func:`record_calibration` as the JSON-able report of ``sense(calibrate=...)``
    (:func:`jifem.uncertainty.calibration.report`, ``names`` the gratings')."""
    cal = record_calibration(cache, record, widths, alpha, perturbation, scatter, **kw)
    return calibration_dict(cal, names, cache.basis, cache.dropped)


def checked_rows(cache: PatternCache, eps: np.ndarray, std, names, widths, alpha: float,
                 exclude_suspect: bool = False, perturbation: Perturbation | None = None):
    """:func:`apply_patterns` and :func:`check_patterns` of a batch: (u, per row [status,
    suspect, p_value]) as :func:`sense` writes them with ``check`` (with
    ``exclude_suspect``: :func:`exclude_suspects`, the suspect column naming every grating
    excluded, separated by ``;``). ``eps`` (n_rows, n_sites) strains, mm/mm; u in mm and rad;
    ``widths`` as :func:`exclude_suspects`'s."""
    u, status = apply_patterns(cache, eps, std, names)
    names = np.asarray(names)
    if exclude_suspect:
        again, excluded, (fault, suspect, p_min, tested) = exclude_suspects(
            cache, eps, widths, alpha, perturbation)
    else:
        fault, suspect, p_min, tested = check_patterns(cache, eps, widths, alpha, perturbation)
    status = np.where(tested | (status != "ok"), status, "unchecked").astype(object)
    status[fault] = "fault"
    sus = [names[suspect[k]] if fault[k] else "" for k in range(len(status))]
    if exclude_suspect:
        rows = np.flatnonzero(excluded.any(axis=1))
        if rows.size:
            u2, _ = apply_patterns(cache, again[rows], std, names)
            u[rows] = u2
            status[rows] = "excluded"
            for k in rows:
                sus[k] = ";".join(names[excluded[k]])
    extra = [[status[k], sus[k], float(p_min[k])] for k in range(len(status))]
    return u, extra


def write_rows(writer, u: np.ndarray, block: Chunk, cols: StrainColumns, n_done: int,
               extra=None) -> int:
    """The writer of :func:`sense`: one CSV row per sample (its number when the file has no
    sample column, the index cells, the outputs to 10 digits, then the cells of ``extra``, a
    list per row, if given); returns the samples written."""
    for k, row in enumerate(u):
        first = [] if cols.sample is not None else [n_done + k]
        writer.writerow(first + [c[k] for c in block.labels] + [f"{v:.10g}" for v in row]
                        + ([] if extra is None else [_text(v) for v in extra[k]]))
    return n_done + len(u)


def _text(v) -> str:
    """A cell of ``extra`` as :func:`write_rows` writes it: a float (a p-value) to 4 digits, ""
    for NaN; text as it is."""
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.4g}"
    return str(v)


def binary_columns(table, path, model: MonitorModel, index_columns=(), drop=()) -> StrainColumns:
    """:func:`strain_columns` of a binary strain file (:func:`jifem.io.strain_binary.open_table`):
    its arrays are the columns.

    Raises:
      ValueError: naming the file: a missing, unexpected or duplicate column, or a strain or
        sensor column that is not numbers.
    """
    where = f"strain file {os.fspath(path)!r}"
    cols = header_columns(list(table.names), model, index_columns, drop, what=where,
                          leading=False)
    for i, (name, dtype) in enumerate(zip(table.names, table.dtypes)):
        if i not in cols.index and np.dtype(dtype).kind not in "biuf":
            raise ValueError(f"{where}: column {name!r} holds {np.dtype(dtype)}, not numbers "
                             "(a label or time column is named in [strains] index_columns or by "
                             "--index-column)")
    return cols


def binary_chunks(table, cols: StrainColumns, path, chunk: int, missing: str = "error"):
    """The reader of :func:`sense` for a binary strain file: yield :class:`Chunk` s of at most
    ``chunk`` rows (``lines``: the row indices from 0). With ``missing="reconstruct"`` a NaN is
    a grating not read.

    Raises:
      ValueError: a NaN (without ``missing="reconstruct"``) or infinite strain, naming the file,
        row and column.
    """
    place = f"strain file {os.fspath(path)!r} row"
    numeric = [c for c in range(len(cols.header)) if c not in cols.index]
    for a, arrays in column_chunks(table, cols.header, chunk):
        n = len(arrays[0])
        values = np.zeros((n, len(cols.header)))
        for c in numeric:
            values[:, c] = arrays[c]
        bad = ~np.isfinite(values)
        if missing == "reconstruct":
            bad &= ~np.isnan(values)
        if bad.any():
            k, c = np.argwhere(bad)[0]
            hint = (" (a grating not read? --missing reconstruct reconstructs without it)"
                    if np.isnan(values[k, c]) else "")
            raise ValueError(f"{place} {a + k}, column {cols.header[c]!r}: {values[k, c]} is not "
                             f"a finite number{hint}")
        yield Chunk(values, [arrays[i] for i in cols.index], np.arange(a, a + n), place)


def write_binary_rows(writer, header: list, u: np.ndarray, block: Chunk, cols: StrainColumns,
                      n_done: int, extra=None) -> int:
    """:func:`write_rows` for a binary output (:class:`jifem.io.strain_binary.TableWriter`):
    one chunk of every column of ``header``: ``sample`` (int64) unless the file has one, the
    index columns, the outputs (float64, mm and rad), then ``extra``'s columns (status and
    suspect as text, p_value as float64). Returns the samples written."""
    data = ([] if cols.sample is not None else [np.arange(n_done, n_done + len(u))])
    data += list(block.labels) + list(np.asarray(u, float).T)
    if extra is not None:
        for name, c in zip(header[len(data):], zip(*extra)):
            data.append(np.asarray(c, float) if name == "p_value" else np.asarray(c, str))
    writer.append(list(zip(header, data)))
    return n_done + len(u)
