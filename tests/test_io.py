"""learn.io: atomic writes (failure, uniqueness, concurrency), temp-file names, JSON, hashing, flatten."""

import hashlib
import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from learn.io import (
    FileLock,
    LockedError,
    atomic_write,
    flatten,
    is_temp_file,
    json_default,
    read_json,
    remove_temp_files,
    sha256_file,
    temp_path,
    write_json,
)
from tests.helpers import ROOT


def names(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir())


# ------------------------------------------------------------------------------ atomic_write

def test_atomic_write_success_replaces_target_and_leaves_no_temp(tmp_path):
    target = tmp_path / "a.txt"
    target.write_text("old")
    with atomic_write(target) as tmp:
        assert tmp.parent == target.parent  # same directory: os.replace stays atomic
        assert tmp != target
        tmp.write_text("new")
        assert target.read_text() == "old"  # nothing visible before the block ends
    assert target.read_text() == "new"
    assert names(tmp_path) == ["a.txt"]


def test_atomic_write_body_raises_leaves_target_untouched_and_no_temp(tmp_path):
    target = tmp_path / "a.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError, match="boom"):
        with atomic_write(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("boom")
    assert target.read_text() == "old"
    assert names(tmp_path) == ["a.txt"]


def test_atomic_write_body_raises_on_new_target_creates_nothing(tmp_path):
    target = tmp_path / "new.json"
    with pytest.raises(KeyError):
        with atomic_write(target) as tmp:
            tmp.write_text("{")
            raise KeyError("x")
    assert names(tmp_path) == []


def test_atomic_write_creates_parent_directories(tmp_path):
    target = tmp_path / "a" / "b" / "c.txt"
    with atomic_write(target) as tmp:
        tmp.write_text("x")
    assert target.read_text() == "x"


def test_atomic_write_onto_a_directory_fails_and_leaves_no_temp(tmp_path):
    """The final rename fails (the target is a directory): the temporary file goes too."""
    (tmp_path / "out.csv").mkdir()
    with pytest.raises(IsADirectoryError):
        with atomic_write(tmp_path / "out.csv") as tmp:
            tmp.write_text("x")
    assert names(tmp_path) == ["out.csv"] and not list((tmp_path / "out.csv").iterdir())


def test_exclusive_write_publishes_once_and_never_overwrites(tmp_path):
    target = tmp_path / "plan.json"
    write_json(target, {"seed": 1}, exclusive=True)
    with pytest.raises(FileExistsError):
        write_json(target, {"seed": 2}, exclusive=True)
    assert read_json(target) == {"seed": 1} and names(tmp_path) == ["plan.json"]


def test_exclusive_write_race_has_exactly_one_winner(tmp_path):
    target, barrier, results = tmp_path / "plan.json", threading.Barrier(8), []

    def writer(i):
        barrier.wait()
        try:
            write_json(target, {"writer": i}, exclusive=True)
            results.append(i)
        except FileExistsError:
            pass

    threads = [threading.Thread(target=writer, args=(i,)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(results) == 1 and read_json(target) == {"writer": results[0]}
    assert names(tmp_path) == ["plan.json"]


def test_file_lock_exclusive_shared_and_released_on_exit(tmp_path):
    lock = tmp_path / ".lock"
    with FileLock(lock, shared=True), FileLock(lock, shared=True):  # shared locks coexist
        with pytest.raises(LockedError, match=f"the data is locked by another process .*{lock}"):
            FileLock(lock, what="the data").acquire()
    with FileLock(lock):
        with pytest.raises(LockedError, match=rf"\(pid {os.getpid()} on "):
            FileLock(lock, shared=True).acquire()
    code = f"from learn.io import FileLock; FileLock({str(lock)!r}).acquire(); import os; os._exit(0)"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)  # dies holding it
    with FileLock(lock):  # the dead holder's lock went with it
        pass


def test_remove_temp_files_only_of_the_given_pids_and_names(tmp_path):
    mine, theirs = temp_path(tmp_path / "a.npy"), temp_path(tmp_path / "b.npy")
    theirs = theirs.with_name(theirs.name.replace(f".{os.getpid()}.", ".1."))
    user = [tmp_path / ".notes.tmp", tmp_path / "x.tmp"]
    for p in [mine, theirs, *user]:
        p.write_text("x")
    assert remove_temp_files(tmp_path, {os.getpid()}, names=lambda n: n == "zzz") == []
    assert remove_temp_files(tmp_path, {os.getpid()}) == [mine]
    assert sorted(names(tmp_path)) == sorted(p.name for p in [theirs, *user])


def test_two_atomic_writes_on_one_target_get_different_temp_names(tmp_path):
    target = tmp_path / "a.npz"
    first, second = atomic_write(target), atomic_write(target)
    with first as t1, second as t2:
        assert t1 != t2
        assert is_temp_file(t1) and is_temp_file(t2)
        t1.write_text("1")
        t2.write_text("2")
    assert target.read_text() == "1"  # the outer block exits last, so its file wins
    assert names(tmp_path) == ["a.npz"]


@pytest.mark.parametrize("suffix, save", [(".npy", np.save), (".npz", np.savez)])
def test_temp_name_keeps_target_suffix_last_for_numpy_writers(tmp_path, suffix, save):
    # np.save / np.savez append their suffix unless the name already ends with it.
    target = tmp_path / f"arr{suffix}"
    with atomic_write(target) as tmp:
        assert tmp.suffix == suffix
        save(tmp, np.arange(5))
    assert names(tmp_path) == [target.name]
    loaded = np.load(target)
    arr = loaded if suffix == ".npy" else loaded["arr_0"]
    np.testing.assert_array_equal(arr, np.arange(5))


def payload(writer: int, size: int = 1 << 18) -> bytes:
    """A file body that identifies its writer in every byte (a mixed file is detectable)."""
    return bytes([65 + writer]) * size


def test_concurrent_thread_writers_never_leave_partial_file_or_temp(tmp_path):
    target = tmp_path / "shared.bin"
    n_writers, n_rounds = 8, 25
    valid = {payload(i) for i in range(n_writers)}
    errors, seen = [], []
    start, done = threading.Barrier(n_writers + 1), threading.Event()

    def write(i):
        try:
            start.wait()
            for _ in range(n_rounds):
                with atomic_write(target) as tmp:
                    with open(tmp, "wb") as f:  # two writes: a shared temp file would interleave
                        body = payload(i)
                        f.write(body[: len(body) // 2])
                        f.write(body[len(body) // 2:])
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)

    def read():
        start.wait()
        while not done.is_set():
            if target.exists():
                seen.append(target.read_bytes())

    threads = [threading.Thread(target=write, args=(i,)) for i in range(n_writers)]
    reader = threading.Thread(target=read)
    for t in [*threads, reader]:
        t.start()
    for t in threads:
        t.join()
    done.set()
    reader.join()
    assert errors == []
    assert target.read_bytes() in valid
    assert seen and all(body in valid for body in seen)
    assert names(tmp_path) == ["shared.bin"]


WRITER = """
import sys
from learn.io import atomic_write
target, i, rounds = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
body = bytes([65 + i]) * (1 << 18)
for _ in range(rounds):
    with atomic_write(target) as tmp:
        with open(tmp, "wb") as f:
            f.write(body[: len(body) // 2])
            f.write(body[len(body) // 2:])
"""


def test_concurrent_process_writers_never_leave_partial_file_or_temp(tmp_path):
    target = tmp_path / "shared.bin"
    n_writers = 8
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    procs = [subprocess.Popen([sys.executable, "-c", WRITER, str(target), str(i), "30"], env=env,
                              stderr=subprocess.PIPE) for i in range(n_writers)]
    seen = []
    while any(p.poll() is None for p in procs):
        if target.exists():
            seen.append(target.read_bytes())
    errs = [p.stderr.read().decode() for p in procs]
    assert [p.returncode for p in procs] == [0] * n_writers, errs
    valid = {payload(i) for i in range(n_writers)}
    assert target.read_bytes() in valid
    assert all(body in valid for body in seen)
    assert names(tmp_path) == ["shared.bin"]


# ------------------------------------------------------------------------------ is_temp_file

def test_is_temp_file_recognises_atomic_write_names_and_filters_by_pid(tmp_path):
    for target in ("a.npz", "labels.parquet", "noext", "x.tar.gz", ".hidden"):
        tmp = atomic_write(tmp_path / target).tmp
        assert is_temp_file(tmp), tmp.name
        assert is_temp_file(str(tmp))
        assert is_temp_file(tmp, pid=os.getpid())
        assert not is_temp_file(tmp, pid=os.getpid() + 1)
        assert not is_temp_file(tmp_path / target)
    assert is_temp_file(Path(".a.npz.123.deadbeef.tmp.npz"), pid=123)
    assert not is_temp_file(Path(".a.npz.123.deadbeef.tmp.npz"), pid=12)


@pytest.mark.parametrize("name", [
    ".notes.tmp",                        # an ordinary dot-file
    "a.npz",                             # a target
    "a.npz.123.deadbeef.tmp.npz",        # no leading dot
    ".a.npz.123.deadbee.tmp.npz",        # 7 hex digits
    ".a.npz.123.DEADBEEF.tmp.npz",       # upper-case hex
    ".a.npz.x23.deadbeef.tmp.npz",       # pid not a number
    ".a.npz.123.deadbeef.npz",           # no .tmp
    ".a.npz.123.deadbeef.tmp.npz.bak",   # something after the suffix
])
def test_is_temp_file_rejects_other_names(name):
    assert not is_temp_file(Path(name))


# ------------------------------------------------------------------------------------- JSON

def test_json_default_numpy_scalars_arrays_and_paths():
    assert json_default(np.float32(1.5)) == 1.5 and type(json_default(np.float32(1.5))) is float
    assert json_default(np.int64(7)) == 7 and type(json_default(np.int64(7))) is int
    assert json_default(np.bool_(True)) is True
    assert json_default(np.arange(6).reshape(2, 3)) == [[0, 1, 2], [3, 4, 5]]
    assert json_default(Path("a/b.txt")) == str(Path("a/b.txt"))
    text = json.dumps({"x": np.float64(0.25), "a": np.array([1.0, 2.0]), "p": Path("d")}, default=json_default)
    assert json.loads(text) == {"x": 0.25, "a": [1.0, 2.0], "p": "d"}


@pytest.mark.parametrize("obj", [{1, 2}, object(), b"bytes", 1 + 2j])
def test_json_default_type_error_otherwise(obj):
    with pytest.raises(TypeError, match=type(obj).__name__):
        json_default(obj)


def test_json_default_complex_numpy_scalar_still_fails_in_dumps():
    with pytest.raises(TypeError):
        json.dumps(np.complex128(1 + 2j), default=json_default)


def test_write_json_round_trip_sorted_and_atomic(tmp_path):
    path = write_json(tmp_path / "o.json", {"b": np.int32(2), "a": [np.float32(0.5)], "n": float("nan")})
    assert path == tmp_path / "o.json"
    text = path.read_text()
    assert text.index('"a"') < text.index('"b"') and text.endswith("\n")
    back = read_json(path)
    assert back["a"] == [0.5] and back["b"] == 2 and np.isnan(back["n"])
    assert names(tmp_path) == ["o.json"]


def test_write_json_unserialisable_leaves_old_file_and_no_temp(tmp_path):
    path = write_json(tmp_path / "o.json", {"a": 1})
    with pytest.raises(TypeError):
        write_json(path, {"a": object()})
    assert read_json(path) == {"a": 1}
    assert names(tmp_path) == ["o.json"]


# ---------------------------------------------------------------------------------- hashing

@pytest.mark.parametrize("size, chunk", [(0, 1 << 22), (1000, 7), (1 << 20, 1 << 22), ((1 << 16) + 3, 1 << 12)])
def test_sha256_file_matches_hashlib(tmp_path, size, chunk):
    data = np.random.default_rng(size).integers(0, 256, size, dtype=np.uint8).tobytes()
    path = tmp_path / "f.bin"
    path.write_bytes(data)
    assert sha256_file(path, chunk=chunk) == hashlib.sha256(data).hexdigest()


def test_sha256_file_differs_for_one_changed_byte(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.write_bytes(b"x" * 100)
    b.write_bytes(b"x" * 99 + b"y")
    assert sha256_file(a, chunk=8) != sha256_file(b, chunk=8)


# ---------------------------------------------------------------------------------- flatten

def test_flatten_nested_mappings_to_dotted_keys():
    nested = {"a": {"b": 1, "c": {"d": "x"}}, "e": [1, {"f": 2}], "g": None}
    assert flatten(nested) == {"a.b": 1, "a.c.d": "x", "e": [1, {"f": 2}], "g": None}
    assert flatten({"k": {"v": 1}}, prefix="p.") == {"p.k.v": 1}
    assert flatten({}) == {}


def test_flatten_accepts_any_mapping():
    from types import MappingProxyType

    assert flatten(MappingProxyType({"a": MappingProxyType({"b": 2})})) == {"a.b": 2}
