"""Binary strain files and outputs of ``jifem sense``: ``.npy``/``.npz`` (numpy) and
``.h5``/``.hdf5`` (HDF5, through the optional h5py), the format chosen by the file's extension
(anything else is CSV text, :mod:`jifem.io.strain_csv`). Read and written in chunks: a record of
a million samples is never held as text, and only the chunk being read is in memory.

A binary file is a table of named 1-D columns of one length, the same columns as the CSV's
header (docs/model-file.md, "Binary strain files"):

- ``.npz``: one array per column, named by it (``np.savez(path, g1=..., g2=..., time=...)``);
  a 0-d string array ``unit`` overrides the model's strain unit (as ``# unit = nm`` in a CSV).
- ``.npy``: one 1-D structured array, one field per column (no ``unit``: the model's).
- ``.h5``/``.hdf5``: one 1-D dataset per column at the file's root; a root attribute ``unit``.

Strain and sensor columns are numbers (any integer or float dtype; float64 in the output); NaN is
a grating not read. Index columns (labels, time) keep their dtype. Outputs are written the same
way: ``sample`` (int64, or the input's sample column), the index columns, the ``<node or
point>.<dof>`` and ``_std`` columns (float64; mm and rad), then ``status`` and ``suspect``
(text) and ``p_value`` (float64, NaN where the CSV leaves it empty).
"""

from __future__ import annotations

import os
import zipfile
from typing import NamedTuple

import numpy as np

__all__ = ["FORMATS", "file_format", "Table", "open_table", "column_chunks", "TableWriter",
           "text_to_numbers"]

#: Binary formats by file extension (lower case); any other extension is CSV text.
FORMATS = {".npy": "npy", ".npz": "npz", ".h5": "hdf5", ".hdf5": "hdf5"}


def file_format(path) -> str:
    """``"csv"``, ``"npy"``, ``"npz"`` or ``"hdf5"`` by the extension of ``path``."""
    return FORMATS.get(os.path.splitext(os.fspath(path))[1].lower(), "csv")


def _h5py(path):
    try:
        import h5py  # noqa: PLC0415
    except ImportError:
        raise ValueError(f"{os.fspath(path)!r} is HDF5: reading and writing it needs h5py "
                         "(pip install h5py), or use .npz") from None
    return h5py


class Table(NamedTuple):
    """An open binary file: its column names (in file order), dtypes, number of rows (samples),
    strain unit (or None: the model's), the reader of rows [a, b) of some columns
    (``read(names, a, b)`` -> list of 1-D arrays, for :func:`column_chunks`) and ``close()``."""

    names: list
    dtypes: list
    rows: int
    unit: str | None
    read: object
    close: object


def _npz_table(path) -> Table:
    where = os.fspath(path)
    zf = zipfile.ZipFile(path)
    try:
        cols, unit = {}, None
        for member in zf.namelist():
            if not member.endswith(".npy"):
                continue
            name = member[:-4]
            with zf.open(member) as f:
                shape, _, dtype = _npy_header(f)
            if shape == ():
                if name != "unit":
                    raise ValueError(f"strain file {where!r}: array {name!r} is a scalar; every "
                                     "column is a 1-D array (the one scalar is 'unit')")
                with zf.open(member) as f:
                    unit = str(np.lib.format.read_array(f, allow_pickle=False))
                continue
            if len(shape) != 1 or dtype.hasobject:
                raise ValueError(f"strain file {where!r}: array {name!r} has shape {shape} and "
                                 f"dtype {dtype}; every column is a 1-D array of numbers or text")
            cols[name] = (member, dtype, shape[0])
    except BaseException:
        zf.close()
        raise
    streams = {}

    def read(names, a, b):
        out = []
        for n in names:
            member, dtype, _ = cols[n]
            if n not in streams:  # one stream per column, read in order
                f = zf.open(member)
                _npy_header(f)
                streams[n] = f
            raw = streams[n].read((b - a) * dtype.itemsize)
            out.append(np.frombuffer(raw, dtype))
        return out

    def close():
        for f in streams.values():
            f.close()
        zf.close()

    names = list(cols)
    return Table(names, [cols[n][1] for n in names],
                 _rows(where, {n: cols[n][2] for n in names}), unit, read, close)


def _npy_header(f):
    """(shape, fortran_order, dtype) of the .npy stream ``f``, left at its data."""
    version = np.lib.format.read_magic(f)
    if version == (1, 0):
        return np.lib.format.read_array_header_1_0(f)
    if version == (2, 0):
        return np.lib.format.read_array_header_2_0(f)
    return np.lib.format._read_array_header(f, version)  # noqa: SLF001  (3.0: utf-8 names)


def _rows(where, lengths: dict) -> int:
    if len(set(lengths.values())) > 1:
        raise ValueError(f"strain file {where!r}: its columns differ in length ({lengths}); "
                         "every column holds one value per sample")
    return next(iter(lengths.values()), 0)


def _npy_table(path) -> Table:
    where = os.fspath(path)
    arr = np.load(path, mmap_mode="r", allow_pickle=False)
    if arr.dtype.names is None or arr.ndim != 1:
        raise ValueError(f"strain file {where!r} holds a {arr.shape} array of {arr.dtype} without "
                         "column names: a .npy record is a 1-D structured array with one field "
                         "per column (the grating names), or give an .npz of one array per "
                         "column")
    names = list(arr.dtype.names)
    return Table(names, [arr.dtype[n] for n in names], arr.shape[0], None,
                 lambda ns, a, b: [np.asarray(arr[n][a:b]) for n in ns], lambda: None)


def _hdf5_table(path) -> Table:
    where = os.fspath(path)
    h5py = _h5py(path)
    f = h5py.File(path, "r")
    try:
        names, dtypes, lengths = [], [], {}
        for n, ds in f.items():
            if not isinstance(ds, h5py.Dataset) or ds.ndim != 1:
                raise ValueError(f"strain file {where!r}: {n!r} is not a 1-D dataset; every "
                                 "column is a 1-D dataset at the file's root")
            text = h5py.check_string_dtype(ds.dtype) is not None
            names.append(n)
            dtypes.append(np.dtype(str) if text else ds.dtype)
            lengths[n] = ds.shape[0]
        unit = f.attrs.get("unit")
        unit = None if unit is None else (unit.decode() if isinstance(unit, bytes) else str(unit))
        rows = _rows(where, lengths)
    except BaseException:
        f.close()
        raise

    def read(ns, a, b):
        out = []
        for n in ns:
            ds = f[n]
            text = h5py.check_string_dtype(ds.dtype) is not None
            out.append(np.asarray(ds.asstr()[a:b] if text else ds[a:b]))
        return out

    return Table(names, dtypes, rows, unit, read, f.close)


def open_table(path) -> Table:
    """Open a binary strain file (:func:`file_format` npy, npz or hdf5); close it with
    ``table.close()``.

    Raises:
      ValueError: naming the file: not a table of 1-D columns of one length, unreadable, or
        HDF5 without h5py. FileNotFoundError.
    """
    fmt = file_format(path)
    opener = {"npz": _npz_table, "npy": _npy_table, "hdf5": _hdf5_table}[fmt]
    if not os.path.exists(path):
        raise FileNotFoundError(f"strain file {os.fspath(path)!r} does not exist")
    try:
        return opener(path)
    except (OSError, zipfile.BadZipFile, EOFError) as err:
        raise ValueError(f"strain file {os.fspath(path)!r} is not a readable {fmt} file "
                         f"({err})") from None


def column_chunks(table: Table, names, chunk: int):
    """Yield (first row, list of 1-D arrays of ``names``) of at most ``chunk`` rows, in order."""
    for a in range(0, table.rows, chunk):
        b = min(a + chunk, table.rows)
        yield a, table.read(names, a, b)


def text_to_numbers(col: np.ndarray) -> np.ndarray:
    """A text column as int64 if every cell is an integer, float64 if every cell is a number,
    else unchanged."""
    if col.dtype.kind not in "US" or not col.size:
        return col
    for kind in (np.int64, float):
        try:
            return col.astype(kind)
        except (ValueError, OverflowError):
            continue
    return col


class TableWriter:
    """A binary output written in chunks: :meth:`append` one chunk of every column (the same
    names each time), :meth:`close` to write the file (``fmt`` npy, npz or hdf5) at ``path``.

    Numbers are spooled to a hidden raw file beside ``path`` (deleted at close or
    :meth:`discard`), so only a chunk is in memory; text columns are kept as arrays until the
    end (their width is known only then). A text column whose every cell is a number is
    written as numbers (:func:`text_to_numbers`).
    """

    def __init__(self, path, fmt: str, spool_dir) -> None:
        if fmt == "hdf5":
            _h5py(path)
        self.path, self.fmt = os.fspath(path), fmt
        self.spool_path = os.path.join(spool_dir, f".{os.path.basename(self.path)}.spool")
        self.spool = open(self.spool_path, "wb")  # noqa: SIM115
        self.names, self.parts, self.offset, self.n = None, None, 0, 0

    def append(self, columns) -> None:
        """One chunk: ``columns`` a list of (name, 1-D array), each of the chunk's length."""
        if self.names is None:
            self.names = [n for n, _ in columns]
            self.parts = [[] for _ in columns]
        for k, (_, a) in enumerate(columns):
            a = np.asarray(a)
            if a.dtype.kind in "USO":
                self.parts[k].append(a.astype(str))
            else:
                a = np.ascontiguousarray(a)
                self.spool.write(a.tobytes())
                self.parts[k].append((self.offset, a.dtype, a.shape[0]))
                self.offset += a.nbytes
        self.n += len(columns[0][1]) if columns else 0

    def _chunks(self, k, mm):
        """The chunks of column k, in order."""
        for p in self.parts[k]:
            if isinstance(p, np.ndarray):
                yield p
            else:
                off, dtype, n = p
                yield np.frombuffer(mm, dtype, n, off) if n else np.empty(0, dtype)

    def _dtype(self, k) -> np.dtype:
        ps = self.parts[k]
        if ps and isinstance(ps[0], np.ndarray):
            return np.result_type(*[p.dtype for p in ps])
        return ps[0][1] if ps else np.dtype(float)

    def close(self, names=None) -> None:
        """Write the file; ``names`` the column names if no chunk was appended."""
        self.spool.close()
        if self.names is None:
            self.names, self.parts = list(names or []), [[] for _ in names or []]
        try:
            size = os.path.getsize(self.spool_path)
            mm = np.memmap(self.spool_path, np.uint8, "r") if size else b""
            cols = []
            for k in range(len(self.names)):
                dtype = self._dtype(k)
                if dtype.kind == "U":  # text: numbers if every cell is one
                    whole = text_to_numbers(np.concatenate(list(self._chunks(k, mm)))
                                            if self.parts[k] else np.empty(0, str))
                    cols.append((whole.dtype, lambda w=whole: iter([w])))
                else:
                    cols.append((dtype, lambda k=k: self._chunks(k, mm)))
            {"npz": self._npz, "npy": self._npy, "hdf5": self._hdf5}[self.fmt](cols)
        finally:
            self.discard()

    def discard(self) -> None:
        """Remove the spool (the output, if any, is the caller's)."""
        if not self.spool.closed:
            self.spool.close()
        if os.path.exists(self.spool_path):
            os.unlink(self.spool_path)

    def _npz(self, cols) -> None:
        with zipfile.ZipFile(self.path, "w", zipfile.ZIP_STORED, allowZip64=True) as zf:
            for name, (dtype, chunks) in zip(self.names, cols):
                with zf.open(f"{name}.npy", "w", force_zip64=True) as f:
                    np.lib.format.write_array_header_2_0(f, {
                        "descr": np.lib.format.dtype_to_descr(dtype), "fortran_order": False,
                        "shape": (self.n,)})
                    for c in chunks():
                        f.write(np.ascontiguousarray(c, dtype).tobytes())

    def _npy(self, cols) -> None:
        dtype = np.dtype([(n, d) for n, (d, _) in zip(self.names, cols)])
        with open(self.path, "wb") as f:  # noqa: PTH123
            np.lib.format.write_array_header_2_0(f, {
                "descr": np.lib.format.dtype_to_descr(dtype), "fortran_order": False,
                "shape": (self.n,)})
            its = [iter(_rechunk(ch(), 1 << 16)) for _, ch in cols]
            done = 0
            while done < self.n:
                parts = [next(it) for it in its]
                block = np.empty(len(parts[0]), dtype)
                for n, p in zip(self.names, parts):
                    block[n] = p
                f.write(block.tobytes())
                done += len(block)

    def _hdf5(self, cols) -> None:
        h5py = _h5py(self.path)
        with h5py.File(self.path, "w", track_order=True) as f:  # the columns' order kept
            for name, (dtype, chunks) in zip(self.names, cols):
                text = dtype.kind == "U"
                ds = f.create_dataset(name, (self.n,), h5py.string_dtype() if text else dtype)
                a = 0
                for c in chunks():
                    ds[a:a + len(c)] = c.astype(object) if text else c
                    a += len(c)


def _rechunk(chunks, size: int):
    """The arrays of ``chunks`` cut and joined into pieces of ``size`` (the last shorter)."""
    buf, n = [], 0
    for c in chunks:
        while len(c):
            take = c[:size - n]
            buf.append(take)
            n += len(take)
            c = c[len(take):]
            if n == size:
                yield np.concatenate(buf)
                buf, n = [], 0
    if buf:
        yield np.concatenate(buf)
