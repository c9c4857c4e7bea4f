"""Generation under faults and concurrency: full disks, dying workers, a killed parent, several
writers on one out_dir, other people's files (issue 11, cases 3, 5, 7, 8, 9)."""

from __future__ import annotations

import errno
import json
import os
import resource
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from learn.config import ConfigError
from learn.dataset.generate import compose_config, run
from learn.dataset.storage import DiskSpaceError, shard_bytes, verify_dataset
from learn.io import LockedError, read_json, temp_target
from tests.helpers import ROOT
from tests.helpers.fs import mount_namespaces, run_on_tmpfs

SCRIPT = str(ROOT / "scripts/generate.py")
#: The real-process cases (a generation with its workers, signals, several writers): `make test-slow`.
SLOW = pytest.mark.slow
# 64 traces of 512 angles per shard; n_traces picks the number of shards.
SMALL = ["storage.shard_size=64", "storage.n_angles=512", "seed=7", "progress=false", "mlflow.enabled=false"]


def _temps(path: Path) -> list[Path]:
    return [p for p in path.rglob("*") if temp_target(p) is not None]


def _run(out, *extra):
    return run(compose_config([f"out_dir={out}", "workers=1", *SMALL, *extra]))


def test_free_space_is_checked_before_each_shard(tmp_path, monkeypatch):
    """Case 3: the third shard finds too little space: a message naming the directory and the
    bytes, the two complete shards kept, nothing half-written, and a re-run finishes."""
    import learn.dataset.storage as storage

    real, calls = storage.shutil.disk_usage, []

    def usage(path):
        calls.append(path)
        u = real(path)
        return u._replace(free=u.free if len(calls) <= 2 else 1000)

    monkeypatch.setattr(storage.shutil, "disk_usage", usage)
    out = tmp_path / "d"
    with pytest.raises(DiskSpaceError) as err:
        _run(out, "n_traces=320")
    need = shard_bytes(64, 512, False)
    assert str(err.value).startswith(f"not enough free space in {out} for shard 2: needs {need:,} bytes, 1,000 free")
    assert sorted(p.name for p in out.glob("shard-*.json")) == ["shard-00000.json", "shard-00001.json"]
    assert not list(out.glob("shard-00002*")) and not _temps(out) and not (out / "manifest.json").exists()
    monkeypatch.setattr(storage.shutil, "disk_usage", real)
    assert _run(out, "n_traces=320")["generated"] == 192 and verify_dataset(out) == []


def test_enospc_while_preallocating_is_a_clean_error(tmp_path, monkeypatch):
    """Case 3: ENOSPC from the file system (the disk filled up under us) is reported, not a Bus error."""
    import learn.dataset.storage as storage

    real, calls = storage.os.posix_fallocate, []

    def fallocate(fd, offset, size):
        calls.append(size)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd, offset, size)

    monkeypatch.setattr(storage.os, "posix_fallocate", fallocate)
    out = tmp_path / "d"
    with pytest.raises(DiskSpaceError, match=rf"^disk full in {out} while writing shard 1 \(No space left"):
        _run(out, "n_traces=192")
    assert [p.name for p in out.glob("shard-*.json")] == ["shard-00000.json"]
    assert not _temps(out) and not list(out.glob("shard-00001*"))


def _generate_on_tmpfs(tmp_path, workers: int, command: list[str]) -> tuple[Path, dict]:
    """``command`` (a generation's interpreter arguments) on a 700 kB tmpfs: (mount point, the
    exit status, stderr, the out_dir's file names, the bytes used on the tmpfs and their sizes)."""
    mnt = tmp_path / "mnt"
    code = f"""
import json, os, shutil, subprocess, sys
p = subprocess.run([sys.executable, *{command!r}, "out_dir={mnt}/d", "workers={workers}", "n_traces=768",
                    *{SMALL!r}, "hydra.run.dir={tmp_path}/h"], capture_output=True, text=True, cwd={str(ROOT)!r})
names = sorted(os.listdir("{mnt}/d"))
print(json.dumps({{"rc": p.returncode, "stderr": p.stderr, "names": names,
                  "used": shutil.disk_usage("{mnt}").used,
                  "sizes": sum(os.path.getsize(os.path.join("{mnt}/d", n)) for n in names)}}))
"""
    return mnt, run_on_tmpfs(mnt, code, size="700k")


def _assert_one_clean_disk_error(res: dict, messages: tuple[str, ...]) -> None:
    """One error line that starts with one of ``messages`` (no BrokenProcessPool, no traceback),
    exit 2, no temporary file left to keep the disk full, complete shards kept, no manifest."""
    assert res["rc"] == 2, res["stderr"]
    lines = [line for line in res["stderr"].splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and lines[0].startswith(messages), res["stderr"]
    assert "Traceback" not in res["stderr"] and "BrokenProcessPool" not in res["stderr"]
    assert not [n for n in res["names"] if temp_target(Path(n))], res["names"]
    assert "manifest.json" not in res["names"] and 1 <= sum(n.endswith(".json") and n.startswith("shard")
                                                            for n in res["names"]) < 12
    assert res["used"] <= res["sizes"] + 64 * 1024  # nothing hidden (sparse temps) keeps it full


@pytest.mark.skipif(not mount_namespaces(), reason="needs unshare -rm (user and mount namespaces)")
@SLOW
def test_full_small_file_system_with_workers(tmp_path):
    """Case 3 for real: a 700 kB tmpfs, two workers. Which clean error comes depends on the workers'
    timing: the free-space check before a shard, or ENOSPC while a worker writes one that the
    other worker's writes no longer leave room for (the next test makes that path certain)."""
    mnt, res = _generate_on_tmpfs(tmp_path, 2, [SCRIPT])
    _assert_one_clean_disk_error(res, (f"error: not enough free space in {mnt}/d for shard",
                                       f"error: disk full in {mnt}/d while writing shard"))


@pytest.mark.skipif(not mount_namespaces(), reason="needs unshare -rm (user and mount namespaces)")
@SLOW
def test_enospc_on_a_real_full_file_system_is_one_clean_line(tmp_path):
    """Case 3, the other path for real: with the free-space checks off, the 700 kB tmpfs fills up
    while a shard is written (its labels' parquet or its arrays): the same clean end."""
    off = ("import sys, learn.dataset.storage as s; s.check_free_space = lambda *a, **k: None; "
           "sys.argv = ['generate', *sys.argv[1:]]; from learn.apps.generate import main; main()")
    mnt, res = _generate_on_tmpfs(tmp_path, 1, ["-c", off])
    _assert_one_clean_disk_error(res, (f"error: disk full in {mnt}/d while writing shard",))


def _allow_core_dumps() -> None:
    """In the child: core dumps as large as the hard limit allows (as where CI has them on)."""
    resource.setrlimit(resource.RLIMIT_CORE, (resource.getrlimit(resource.RLIMIT_CORE)[1],) * 2)


def _start(out, tmp_path, *extra, preexec_fn=None):
    """The generation script in its own session, its working directory (where a core lands) in tmp_path."""
    return subprocess.Popen([sys.executable, SCRIPT, f"out_dir={out}", *SMALL, "n_traces=2560", *extra,
                             f"hydra.run.dir={tmp_path / 'h'}"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True, cwd=tmp_path, preexec_fn=preexec_fn)


def _wait_for(predicate, proc, seconds=120):
    deadline = time.monotonic() + seconds
    while not predicate():
        assert proc.poll() is None, proc.communicate()[1][-3000:]
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.003)


@SLOW
def test_a_worker_killed_by_sigbus_is_reported(tmp_path):
    """Case 3: a worker dying of SIGBUS (what a full disk under a memory map does) gives one line
    naming the signal, the shards and the directory; the run's temporary files are removed. With core
    dumps on (as on CI) the pool's own thread reaps the dead worker while we read its status: the
    signal must still be named."""
    out = tmp_path / "d"
    proc = _start(out, tmp_path, "workers=2", preexec_fn=_allow_core_dumps)
    worker_temp = lambda: [t for p in out.glob(".shard-*.strain.npy.*") if (t := temp_target(p)) and t[1] != proc.pid]
    try:
        _wait_for(lambda: out.is_dir() and worker_temp(), proc)
        os.kill(worker_temp()[0][1], signal.SIGBUS)
        _, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        for core in tmp_path.glob("core*"):  # ~100 MB each: not kept among pytest's last runs
            core.unlink()
    assert proc.returncode == 2, stderr
    (line,) = [s for s in stderr.splitlines() if s.startswith("error:")]
    assert "killed by SIGBUS" in line and "disk full" in line and str(out) in line and "shard(s) [" in line
    assert "Traceback" not in stderr
    assert not _temps(out) and not (out / "manifest.json").exists()


def _children(pid: int) -> list[int]:
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
@SLOW
def test_killing_the_parent_kills_its_workers(tmp_path):
    """Case 7: after kill -9 of the parent its workers are gone within seconds and commit nothing."""
    out = tmp_path / "d"
    proc = _start(out, tmp_path, "workers=2")
    try:
        _wait_for(lambda: len(list(out.glob("shard-*.json"))) >= 1 and len(_children(proc.pid)) >= 2, proc)
        workers = _children(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        gone_at = time.time()  # reaped: the parent no longer exists
        at_death = {p.name for p in out.glob("shard-*.json")}
        deadline = time.monotonic() + 5
        while any(_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not [w for w in workers if _alive(w)], "workers outlived their parent"
        time.sleep(1.0)
        records = {p.name: p.stat().st_mtime for p in out.glob("shard-*.json")}
        assert set(records) == at_death, "a shard was committed after the parent died"
        assert max(records.values()) <= gone_at + 0.01  # (file times are coarse, a few ms)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)


WRITER = """
import json, sys, time, pathlib
from learn.dataset.generate import compose_config, run
from learn.config import UserError
go, ready = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
cfg = compose_config(sys.argv[3:])
ready.touch()
while not go.exists():
    time.sleep(0.0005)
try:
    print(json.dumps({"status": run(cfg)["status"]}))
except Exception as exc:
    print(json.dumps({"error": type(exc).__name__, "user": isinstance(exc, UserError), "message": str(exc)}))
"""


@SLOW
def test_concurrent_writers_on_one_out_dir(tmp_path):
    """Case 5: three writers (two seeds) released together on one out_dir. One makes the dataset,
    the others are refused cleanly (locked, or another configuration); nothing is mixed; later,
    the other seed is refused without touching the complete dataset."""
    out = tmp_path / "d"
    go = tmp_path / "go"
    procs = []
    for i, seed in enumerate([7, 8, 7]):
        ready = tmp_path / f"ready{i}"
        procs.append((ready, subprocess.Popen(
            [sys.executable, "-c", WRITER, str(go), str(ready), f"out_dir={out}", "workers=1", *SMALL,
             f"seed={seed}", "n_traces=192"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)))
    deadline = time.monotonic() + 120
    while not all(r.exists() for r, _ in procs):
        assert time.monotonic() < deadline and all(p.poll() is None for _, p in procs)
        time.sleep(0.002)
    go.touch()  # the barrier: every writer starts now
    results = []
    for _, p in procs:
        stdout, stderr = p.communicate(timeout=120)
        assert p.returncode == 0, stderr[-3000:]
        results.append(json.loads(stdout.strip().splitlines()[-1]))
    assert sum(r.get("status") == "complete" for r in results) >= 1, results
    for r in results:
        assert r.get("status") == "complete" or (r["user"] and r["error"] in ("LockedError", "ConfigError")), r
    manifest, plan = read_json(out / "manifest.json"), read_json(out / "plan.json")
    assert manifest["plan_hash"] == plan["plan_hash"]
    assert {read_json(p)["plan_hash"] for p in out.glob("shard-*.json")} == {plan["plan_hash"]}
    assert verify_dataset(out) == [] and not _temps(out)
    seed = manifest["config"]["seed"]
    # A writer with the other seed afterwards: refused, and the dataset is left byte for byte.
    files = lambda: {p.name: (p.stat().st_mtime_ns, p.stat().st_size) for p in out.rglob("*")
                     if p.is_file() and p.name != ".generate.lock"}
    before = files()
    with pytest.raises(ConfigError, match="different configuration"):
        _run(out, f"seed={15 - seed}", "n_traces=192")
    assert files() == before


def test_a_second_writer_is_refused_while_one_holds_the_lock(tmp_path):
    """Case 5: the lock is held for the whole run; a shard job (shared lock) is refused too."""
    from learn.dataset.storage import LOCK
    from learn.io import FileLock

    out = tmp_path / "d"
    out.mkdir()
    with FileLock(out / LOCK, what=f"out_dir {out}"):
        for extra in ((), ("shard=0",)):
            with pytest.raises(LockedError, match=rf"out_dir {out} is locked by another process \(pid {os.getpid()}"):
                _run(out, "n_traces=128", *extra)
    assert sorted(p.name for p in out.iterdir()) == [LOCK]  # the refused writers changed nothing


def test_only_this_runs_temporary_files_are_removed(tmp_path):
    """Cases 5 and 8: a user's files (``.x.tmp`` too) and a live writer's temporary file survive a
    run; a dead writer's temporary dataset file is removed."""
    out = tmp_path / "d"
    out.mkdir()
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    keep = [out / "notes.txt", out / ".draft.tmp", out / ".scratch.tmp.npy",
            out / f".report.csv.{gone.pid}.0123abcd.tmp.csv",                       # not a dataset file
            out / f".shard-00001.strain.npy.{sleeper.pid}.deadbeef.tmp.npy"]       # a live writer's
    dead = out / f".shard-00002.strain.npy.{gone.pid}.0badf00d.tmp.npy"
    try:
        for p in [*keep, dead]:
            p.write_bytes(b"user data")
        _run(out, "n_traces=128")
        assert all(p.read_bytes() == b"user data" for p in keep)
        assert not dead.exists()
    finally:
        sleeper.kill()
        sleeper.wait()


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_tracking_store_fails_before_any_work(tmp_path, monkeypatch):
    """Case 9: MLFLOW_TRACKING_URI (the config says null) is checked first: one error in seconds
    naming it, and no shard is made."""
    uri = f"http://127.0.0.1:{_closed_port()}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    out = tmp_path / "d"
    t0 = time.monotonic()
    with pytest.raises(ConfigError, match=rf"^MLFLOW_TRACKING_URI='{uri}': the tracking server is not reachable"):
        run(compose_config([f"out_dir={out}", "workers=1", *SMALL, "n_traces=128", "mlflow.enabled=true"]))
    assert time.monotonic() - t0 < 10 and not out.exists()
    with pytest.raises(ConfigError, match=r"^mlflow.tracking_uri='sqlite:///.*/nodir/m.db': directory .* does not"):
        run(compose_config([f"out_dir={out}", *SMALL, "n_traces=128", "mlflow.enabled=true",
                            f"mlflow.tracking_uri=sqlite:///{tmp_path}/nodir/m.db"]))
