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
"""

from __future__ import annotations

import csv
import math
import os
import secrets
import sys
import warnings
from typing import NamedTuple

import numpy as np

from jifem.inverse.plan import make_plan
from jifem.io import checks
from jifem.io.model_file import (MonitorModel, check_unit, load_model, model_operator,
                                 output_columns)
from jifem.io.model_forward import model_pieces
from jifem.io.record_io import check_record, record_columns
from jifem.io.schema import UNITS
from jifem.sensors import wavelength_to_strain
from jifem.uncertainty import moments as error_model
from jifem.uncertainty.measured import check_uncertainty, measured_std, strain_jacobian_map
from jifem.uncertainty.perturbation import Perturbation, paper_perturbation
from jifem.uncertainty.readout import make_pieces, site_lengths

__all__ = ["DELIMITERS", "INDEX_PREFIXES", "MAX_MICROSTRAIN", "MIN_MICROSTRAIN",
           "StrainRangeWarning", "StrainColumns", "Chunk", "read_chunks", "chunk_strains",
           "apply_operator", "write_rows", "check_delimiter", "strain_columns",
           "check_output", "sense", "sample_std"]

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
        ``sample`` (written as the output's first column) or None.
    """

    delimiter: str
    header: list
    order: list
    reference: int | None
    index: list
    sample: int | None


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


def strain_columns(line: str, model: MonitorModel, delimiter: str | None = None,
                   index_columns=()) -> StrainColumns:
    """Read the header line of a strain file.

    Args:
      line: the header line. model: the parsed model file.
      delimiter: the separator, or None to take the one of :data:`DELIMITERS` that finds the most
        grating names (comma on a tie).
      index_columns: names of columns to carry to the output, besides the model's.

    Raises:
      ValueError: a missing, unexpected or duplicate column, or an index column not in the header.
    """
    expected = list(model.names) + ([model.reference] if model.reference else [])
    if delimiter is None:
        delimiter = max(DELIMITERS, key=lambda d: (
            len({c.strip() for c in _split(line, d)} & set(expected)), d == ","))
    header = [h.strip() for h in _split(line, delimiter)]
    wanted = list(model.index_columns) + [c for c in index_columns
                                          if c not in model.index_columns]
    absent = [c for c in wanted if c not in header]
    if absent:
        raise ValueError(f"strain file: index column(s) {absent} are not in the header "
                         f"{header}")
    if (header and header[0] not in expected and header[0] not in wanted
            and header[0].lower().startswith(INDEX_PREFIXES)):
        wanted.insert(0, header[0])
    missing = [n for n in expected if n not in header]
    extra = [h for h in header if h not in expected and h not in wanted]
    if missing:
        hint = ""
        if set(header) == {line.strip()} and any(d in line for d in DELIMITERS):
            hint = "; is the delimiter right (--delimiter)?"
        raise ValueError(f"strain file: missing column(s) {missing}"
                         + (f", unexpected column(s) {extra}" if extra else "")
                         + f" (the model's gratings are {list(model.names)}; columns are separated "
                           f"by {DELIMITERS[delimiter]}s){hint}")
    if extra:
        raise ValueError(f"strain file: unexpected column(s) {extra}; the columns must be the "
                         f"model's grating names {list(model.names)}, and label or time columns "
                         "named in [strains] index_columns or by --index-column")
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise ValueError(f"strain file: duplicate column(s) {dup}")
    index = sorted((header.index(c) for c in wanted), key=lambda i: header[i].lower() != "sample")
    sample = index[0] if index and header[index[0]].lower() == "sample" else None
    return StrainColumns(delimiter=delimiter, header=header,
                         order=[header.index(n) for n in model.names],
                         reference=header.index(model.reference) if model.reference else None,
                         index=index, sample=sample)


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


def _check_range(eps, a, cols, lines, unit, max_micro, strict, rec: _Range) -> _Range:
    over = np.abs(eps) > max_micro * 1e-6
    largest = max(rec.largest, float(np.max(np.abs(eps), initial=0.0)))
    rec = rec._replace(lowest=min(rec.lowest, float(np.min(eps, initial=math.inf))),
                       highest=max(rec.highest, float(np.max(eps, initial=-math.inf))))
    if not over.any():
        return rec._replace(largest=largest)
    k, j = np.argwhere(over)[0]
    col = cols.header[cols.order[j]]
    value = f"{a[k, cols.order[j]]:.6g} {unit}"
    if unit != "microstrain":
        value += f" = {eps[k, j] * 1e6:.4g} microstrain"
    where = (f"strain file line {lines[k]}, column {col!r}: {value} is beyond the plausible range "
             f"(|strain| <= {max_micro:g} microstrain); is the unit right?")
    if strict:
        raise ValueError(where + " (refused by --strict)")
    return rec._replace(n_over=rec.n_over + int(over.sum()), first=rec.first or where,
                        largest=largest)


def sense(model_path, strains_path, out_path, chunk: int = 4096,
          progress: bool | None = None, stream=None, *, delimiter: str | None = None,
          index_columns=(), strict: bool = False,
          max_microstrain: float = MAX_MICROSTRAIN, uncertainty: str | None = None,
          perturbation: Perturbation | None = None, record: str | None = None,
          prior: str = "rw") -> int:
    """Reconstruct every sample of a strain CSV and write the displacements CSV.

    The file is processed in chunks of ``chunk`` rows with one fixed operator G. The output goes
    to a temporary file beside it that is renamed at the end: on any error no (partial) output is
    left, and the inputs are never written.

    Args:
      model_path: TOML/JSON model file. strains_path: CSV. out_path: output CSV (not an input).
      chunk: rows per chunk. progress: show a text bar on ``stream`` (default stderr) when the
        file has more than one chunk (None) or always (True) / never (False).
      delimiter: ``","``, ``";"`` or tab; default detected from the header.
      index_columns: names of columns carried to the output, besides the model's.
      strict: refuse (ValueError) instead of warn on implausible strains.
      max_microstrain: the plausible limit of |strain|, microstrain.
      uncertainty: None (no std columns: the output is as without it), "full" or "noise": a
        ``<column>_std`` column per displacement column (:func:`sample_std`).
      perturbation: the perturbation model of the std columns (default the paper's,
        :func:`jifem.uncertainty.perturbation.paper_perturbation`).
      record: None (each sample on its own), "smooth" or "filter": the whole record through
        the smoother or the on-line filter (:func:`jifem.io.record_io.record_columns`; the std
        columns are then its posterior stds). prior: the record's prior, "rw" or "irw".

    Returns:
      The number of samples written.

    Warns:
      StrainRangeWarning: on cells beyond ``max_microstrain`` (naming the first by line and
        column), or a file whose largest |strain| is below 0.1 microstrain.

    Raises:
      ValueError: naming the file, row or column at fault (missing/extra column, non-numeric cell,
        unknown unit, unsolvable layout, output equal to an input or in a missing folder);
        FileNotFoundError.
    """
    stream = stream or sys.stderr
    delimiter = check_delimiter(delimiter)
    folder = check_output(out_path, [("model file", model_path), ("strain file", strains_path)])
    model = load_model(model_path)
    op = model_operator(model)
    G = np.asarray(op.G)
    Gp = np.asarray(op.G_points).reshape(-1, G.shape[1])
    Gall = np.concatenate([G, Gp])  # (n_out, n_sites)
    std = None if uncertainty is None or record else sample_std(model, Gall, uncertainty,
                                                                 perturbation)
    record = None if record is None else check_record(record)
    with open(strains_path, newline="", encoding="utf-8-sig") as fh:
        try:
            total = sum(1 for line in fh if line.strip() and not line.lstrip().startswith("#")) - 1
        except UnicodeDecodeError as err:
            raise ValueError(f"strain file {os.fspath(strains_path)!r} is not UTF-8 text ({err}); "
                             "save it as CSV UTF-8") from None
    show = progress if progress is not None else total > chunk
    tmp, fd = _temporary(out_path, folder)
    n_done, bar, rec = 0, False, _Range()
    span = float(np.linalg.norm(np.ptp(np.asarray(model.frame.nodes, float), axis=0)))
    large_on = "large-deflection" not in model.checks_off
    try:
        with open(strains_path, newline="", encoding="utf-8-sig") as fh, \
                os.fdopen(fd, "w", newline="") as out:
            line, unit, line_no = _header(fh)
            unit = check_unit(unit or model.unit)
            cols = strain_columns(line, model, delimiter, index_columns)
            w = csv.writer(out)
            w.writerow((["sample"] if cols.sample is None else [])
                       + [cols.header[i] for i in cols.index] + output_columns(model)
                       + ([] if uncertainty is None else [f"{c}_std"
                                                          for c in output_columns(model)]))
            blocks, rows = read_chunks(fh, cols, line_no, chunk), None
            if record:  # the smoother reads the whole record before it writes a sample
                blocks, parts = list(blocks), []
                for b in blocks:
                    e, rec = chunk_strains(b, cols, unit, model, max_microstrain, strict, rec)
                    parts.append(e)
                u_all = record_columns(model, Gall, np.concatenate(parts), record, uncertainty,
                                       perturbation, prior)
                rows = iter(np.split(u_all, np.cumsum([len(p) for p in parts])[:-1]))
            for chunk_ in blocks:
                if rows is None:
                    eps, rec = chunk_strains(chunk_, cols, unit, model, max_microstrain, strict,
                                             rec)
                    u = apply_operator(eps, Gall, std)
                else:
                    u = next(rows)
                if large_on:
                    rec = _check_deflection(u[:, :Gall.shape[0]], chunk_, output_columns(model),
                                            span, strict, rec)
                n_done = write_rows(w, u, chunk_, cols, n_done)
                if show and len(chunk_.lines) == chunk:  # a full chunk (the last: below)
                    _progress(n_done, total, stream)
                    bar = True
            low = _too_small(rec, unit) or _wavelength_like(rec, unit, model)
            if low and strict:
                raise ValueError(low + " (refused by --strict)")
            if show:
                _progress(n_done, total, stream)
                bar = True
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
                                     lambda k, j: f"strain file line {block.lines[k]}: {names[j]}")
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


def _cell(cell: str, line_no: int, column: str, delimiter: str) -> float:
    try:
        v = float(cell)
    except ValueError:
        v = math.nan
    if not math.isfinite(v):
        hint = ""
        if delimiter != "," and "," in cell:
            hint = " (a decimal comma? write decimal points)"
        raise ValueError(f"strain file line {line_no}, column {column!r}: {cell!r} is not a "
                         f"finite number{hint}")
    return v


def sample_std(model: MonitorModel, G, uncertainty: str = "full",
               perturbation: Perturbation | None = None):
    """The standard deviations of a model's outputs as a function of a batch of strains.

    Args:
      model: the parsed model file. G: (n_out, n_sites) its operator (nodes, then points).
      uncertainty: "full" or "noise" (:mod:`jifem.uncertainty.measured`).
      perturbation: default the paper's (dx = 5 % of the length of the member's piece each grating
        lies on, 9 deg, 9 deg, 3 sigma = 5 %).

    Returns:
      A function (n_rows, n_sites) strains, mm/mm -> (n_rows, n_out) numpy std, mm and rad.

    Raises:
      ValueError: on an unknown uncertainty.
    """
    check_uncertainty(uncertainty)
    perturbation = paper_perturbation() if perturbation is None else perturbation
    plan = make_plan(model.frame, model.sites, model.forms, elements=model.elements,
                     points=model.points, solve=model.solve)
    K = strain_jacobian_map(plan, model.frame, model.sites.x, model.sites.theta,
                            model.sites.beta)
    lengths = site_lengths(model.sites, make_pieces(model_pieces(model)))
    widths = error_model.half_widths(perturbation, lengths, plan.n_sites)

    def std(eps):
        return np.asarray(measured_std(G, K, eps, widths, perturbation, uncertainty))

    return std


class Chunk(NamedTuple):
    """A block of samples read from a strain CSV (:func:`read_chunks`).

    Attributes:
      values: (n_rows, n_columns) the numeric cells (0 in index columns), file units.
      labels: per row, the index columns' cells (text). lines: per row, its line number.
    """

    values: np.ndarray
    labels: list
    lines: list


def read_chunks(fh, cols: StrainColumns, line_no: int, chunk: int):
    """The reader of :func:`sense`: yield :class:`Chunk` s of at most ``chunk`` samples from an
    open strain CSV after its header (``line_no``: the header's line), skipping blank and ``#``
    lines.

    Raises:
      ValueError: a row with another number of cells than the header, a non-numeric cell
        (naming the line and column).
    """
    numeric = [c for c in range(len(cols.header)) if c not in cols.index]
    rows, labels, lines = [], [], []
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
            vals[c] = _cell(cells[c], line_no, cols.header[c], cols.delimiter)
        rows.append(vals)
        labels.append([cells[i].strip() for i in cols.index])
        lines.append(line_no)
        if len(rows) == chunk:
            yield Chunk(np.asarray(rows, float), labels, lines)
            rows, labels, lines = [], [], []
    if rows:
        yield Chunk(np.asarray(rows, float), labels, lines)


def chunk_strains(block: Chunk, cols: StrainColumns, unit: str, model: MonitorModel,
                  max_micro: float, strict: bool, rec: _Range) -> tuple[np.ndarray, _Range]:
    """(n_rows, n_sites) strains (mm/mm) of a chunk in the model's grating order (temperature
    compensated, wavelengths converted), and the plausibility record updated."""
    a = block.values
    ref = None if cols.reference is None else a[:, cols.reference]
    eps = _to_strain(a[:, cols.order], ref, unit, model)
    return eps, _check_range(eps, a, cols, block.lines, unit, max_micro, strict, rec)


def apply_operator(eps: np.ndarray, Gall: np.ndarray, std=None) -> np.ndarray:
    """The operator application of :func:`sense`: (n_rows, n_out) outputs G eps, mm and rad,
    and with ``std`` (:func:`sample_std`) the (n_rows, n_out) std columns after them."""
    u = eps @ Gall.T
    if std is not None:
        u = np.concatenate([u, std(eps)], axis=1)
    return u


def write_rows(writer, u: np.ndarray, block: Chunk, cols: StrainColumns, n_done: int) -> int:
    """The writer of :func:`sense`: one CSV row per sample (its number when the file has no
    sample column, the index cells, the outputs to 10 digits); returns the samples written."""
    for k, row in enumerate(u):
        first = [] if cols.sample is not None else [n_done + k]
        writer.writerow(first + block.labels[k] + [f"{v:.10g}" for v in row])
    return n_done + len(u)
