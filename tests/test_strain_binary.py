"""Binary strain records of jifem sense (.npz, .npy; .h5 where h5py is installed): the same
outputs as the CSV path, and errors that name the file and the column."""

import jax

jax.config.update("jax_enable_x64", True)

import csv  # noqa: E402
import pathlib  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jifem.cli import main  # noqa: E402
from jifem.io.strain_csv import load_model, model_operator, sense  # noqa: E402

MODEL = pathlib.Path(__file__).parent.parent / "examples" / "cantilever" / "model.toml"


@pytest.fixture(scope="module")
def record():
    """(model, time (T,), micro (T, n) with one NaN cell) of a short record."""
    model = load_model(MODEL)
    rng = np.random.default_rng(3)
    micro = rng.normal(scale=250.0, size=(11, len(model.names)))
    micro[4, 2] = np.nan
    return model, 0.01 * np.arange(11), micro


def _write(path, model, time, micro):
    """The record as a CSV (every digit: repr), an .npz or a structured .npy."""
    names = list(model.names)
    if path.suffix == ".csv":
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["time"] + names)
            for t, row in zip(time, micro):
                w.writerow([repr(float(t))] + ["" if np.isnan(v) else repr(float(v))
                                               for v in row])
    elif path.suffix == ".npz":
        np.savez(path, time=time, **{n: micro[:, j] for j, n in enumerate(names)})
    else:
        rec = np.zeros(len(time), [("time", float)] + [(n, float) for n in names])
        rec["time"] = time
        for j, n in enumerate(names):
            rec[n] = micro[:, j]
        np.save(path, rec)


def test_binary_round_trip_equals_the_csv_path(record, tmp_path):
    model, time, micro = record
    kw = dict(chunk=4, progress=False, uncertainty="noise", missing="reconstruct")
    for src in ("s.csv", "s.npz", "s.npy"):
        _write(tmp_path / src, model, time, micro)
        for out in ("o.csv", "o.npz"):
            sense(MODEL, tmp_path / src, tmp_path / f"{src}-{out}", **kw)
    text = (tmp_path / "s.csv-o.csv").read_text()
    # reading: a binary record gives the CSV's output to the digit
    assert (tmp_path / "s.npz-o.csv").read_text() == text
    assert (tmp_path / "s.npy-o.csv").read_text() == text
    rows = list(csv.reader(text.splitlines()))
    header, body = rows[0], rows[1:]
    z = np.load(tmp_path / "s.npz-o.npz")
    assert list(z.keys()) == header  # the same columns, in the same order
    assert z["sample"].dtype == np.int64 and z["time"].dtype == np.float64
    assert z["status"][4].startswith("unobservable") and z["status"][0] == "ok"  # 8 for 8
    np.testing.assert_array_equal(z["status"], [r[-1] for r in body])
    num = [h for h in header if h not in ("sample", "status")]
    want = np.asarray([[np.nan if r[header.index(h)] in ("", "nan") else float(
        r[header.index(h)]) for h in num] for r in body])
    got = np.stack([z[h] for h in num], axis=1)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)  # the CSV's 10 digits
    # writing: the binary output is the operator's own to 1e-12 (full float64)
    op = model_operator(model)
    G = np.concatenate([np.asarray(op.G), np.asarray(op.G_points).reshape(-1, len(model.names))])
    u = micro[[0, 10]] * 1e-6 @ G.T
    cols = [h for h in header[2:] if not h.endswith("_std") and h != "status"]
    np.testing.assert_allclose(np.stack([z[h][[0, 10]] for h in cols], axis=1), u,
                               rtol=1e-12, atol=1e-15)
    # .csv -> .npz, .npz -> .npz and .npz -> .npy (one structured array) agree to the bit
    z2 = np.load(tmp_path / "s.csv-o.npz")
    sense(MODEL, tmp_path / "s.npz", tmp_path / "o.npy", **kw)
    y = np.load(tmp_path / "o.npy")
    assert list(y.dtype.names) == header
    for h in header:
        np.testing.assert_array_equal(z2[h], z[h])
        np.testing.assert_array_equal(y[h], z[h])


def test_binary_record_refuses_a_missing_column_and_a_nan_by_name(record, tmp_path):
    model, time, micro = record
    cols = {n: micro[:, j] for j, n in enumerate(model.names) if n != "g5"}
    np.savez(tmp_path / "gap.npz", **cols)
    with pytest.raises(ValueError, match=r"gap\.npz.*missing column\(s\) \['g5'\]"):
        sense(MODEL, tmp_path / "gap.npz", tmp_path / "o.npz", progress=False)
    _write(tmp_path / "nan.npz", model, time, micro)
    with pytest.raises(ValueError, match=r"nan\.npz' row 4, column 'g3': nan"):
        sense(MODEL, tmp_path / "nan.npz", tmp_path / "o.npz", progress=False)
    np.save(tmp_path / "plain.npy", micro)
    with pytest.raises(ValueError, match=r"plain\.npy.*structured array"):
        sense(MODEL, tmp_path / "plain.npy", tmp_path / "o.csv", progress=False)
    assert not (tmp_path / "o.npz").exists() and not (tmp_path / "o.csv").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gap.npz", "nan.npz", "plain.npy"]


def test_cli_reads_and_writes_hdf5(record, tmp_path):
    h5py = pytest.importorskip("h5py")
    model, time, micro = record
    ok = np.nan_to_num(micro) + 1.0
    with h5py.File(tmp_path / "s.h5", "w") as f:  # alphabetical: time is not first
        f["time"] = time
        for j, n in enumerate(model.names):
            f[n] = ok[:, j] * 1e-6
        f.attrs["unit"] = "strain"
    np.savez(tmp_path / "s.npz", unit=np.array("strain"), time=time,
             **{n: ok[:, j] * 1e-6 for j, n in enumerate(model.names)})
    for src, out in (("s.h5", "o.h5"), ("s.npz", "o.npz")):
        assert main(["sense", str(MODEL), str(tmp_path / src), "-o", str(tmp_path / out),
                     "--no-progress"]) == 0
    z = np.load(tmp_path / "o.npz")
    with h5py.File(tmp_path / "o.h5") as f:
        assert list(f.keys()) == list(z.keys())
        for k in z.keys():
            np.testing.assert_array_equal(f[k][:], z[k])
