"""The program store's size limit (jifem.optim.store_size): least recently used files first."""

import os

import pytest

from jifem.optim import store_size


def _file(folder, name, size, mtime):
    path = folder / name
    path.write_bytes(b"x" * size)
    os.utime(path, (mtime, mtime))
    return path


def test_prune_deletes_the_least_recently_used_until_the_store_fits(tmp_path):
    old = _file(tmp_path, "a-1.pkl", 400, 1_000)
    mid = _file(tmp_path, "b-2.exe", 300, 2_000)
    new = _file(tmp_path, "c-3.exe", 300, 3_000)
    other = _file(tmp_path, "notes.txt", 5_000, 0)  # not the store's: never deleted
    store_size.touch(str(old))  # loaded just now: used last
    assert store_size.prune(str(tmp_path), limit=700) == [str(mid)]
    assert old.exists() and new.exists() and other.exists() and not mid.exists()
    assert store_size.prune(str(tmp_path), limit=700) == []  # 700 bytes fit


def test_prune_keeps_the_file_just_written_even_alone_over_the_limit(tmp_path):
    a = _file(tmp_path, "a.exe", 100, 1_000)
    big = _file(tmp_path, "big.pkl", 1_000, 500)
    assert store_size.prune(str(tmp_path), limit=10, keep=str(big)) == [str(a)]
    assert big.exists()


def test_limit_from_the_environment(monkeypatch):
    monkeypatch.delenv(store_size.MAX_ENV, raising=False)
    assert store_size.max_bytes() == store_size.DEFAULT_MAX_MB * 2**20
    monkeypatch.setenv(store_size.MAX_ENV, "1.5")
    assert store_size.max_bytes() == int(1.5 * 2**20)
    monkeypatch.setenv(store_size.MAX_ENV, "0")
    assert store_size.max_bytes() is None
    assert store_size.prune("/nonexistent/folder") == []
    monkeypatch.setenv(store_size.MAX_ENV, "lots")
    with pytest.raises(ValueError, match="JIFEM_STORE_MAX_MB='lots'"):
        store_size.max_bytes()
