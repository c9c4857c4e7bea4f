"""Small private file systems for fault tests: a size-limited or read-only tmpfs in a mount namespace.

``unshare -rm`` (a user and mount namespace) lets an unprivileged process mount its own tmpfs;
the mount exists only inside the command, so the command reports what it finds as JSON.
Where namespaces are not available the tests that need them are skipped (the mocked variants
of the same faults still run).
"""

from __future__ import annotations

import functools
import json
import shutil
import subprocess
import sys
from pathlib import Path


@functools.lru_cache(maxsize=1)
def mount_namespaces() -> bool:
    """True when ``unshare -rm`` can mount a tmpfs here."""
    if shutil.which("unshare") is None:
        return False
    probe = subprocess.run(["unshare", "-rm", "sh", "-c", "mount -t tmpfs -o size=64k tmpfs /mnt 2>/dev/null "
                            "|| mount -t tmpfs -o size=64k tmpfs /tmp"], capture_output=True, timeout=30)
    return probe.returncode == 0


def run_on_tmpfs(mountpoint: Path, code: str, size: str = "1m", read_only: bool = False,
                 timeout: float = 180) -> dict:
    """Run Python ``code`` with a fresh tmpfs of ``size`` mounted on ``mountpoint``; return the
    JSON object it prints on its last stdout line (plus ``_stderr``)."""
    Path(mountpoint).mkdir(parents=True, exist_ok=True)
    options = f"size={size}" + (",ro" if read_only else "")
    done = subprocess.run(["unshare", "-rm", "sh", "-c", f'mount -t tmpfs -o {options} tmpfs "$0" && exec "$1" -c "$2"',
                           str(mountpoint), sys.executable, code],
                          capture_output=True, text=True, timeout=timeout, cwd=Path(__file__).resolve().parents[2])
    assert done.returncode == 0, done.stderr[-3000:]
    return {**json.loads(done.stdout.strip().splitlines()[-1]), "_stderr": done.stderr}


def break_deflated(path, key: str, at: float) -> None:
    """Make the deflated data of member ``key`` of an ``.npz`` invalid from fraction ``at`` of the array on
    (an invalid block type there: zlib.error when read; flipped bytes mostly decode to garbage instead)."""
    import zipfile
    import zlib

    path = Path(path)
    with zipfile.ZipFile(path) as z:
        info, raw = z.getinfo(f"{key}.npy"), z.read(f"{key}.npy")
    packer = zlib.compressobj(6, zlib.DEFLATED, -15)  # raw deflate, as in a zip member
    good = packer.compress(raw[:int(at * len(raw))]) + packer.flush(zlib.Z_FULL_FLUSH)
    data = good + b"\x07"  # BFINAL = 1, BTYPE = 11 (reserved)
    assert len(data) < info.compress_size, "the array compresses too well to break it there"
    blob = bytearray(path.read_bytes())
    name_len, extra_len = (int.from_bytes(blob[info.header_offset + i:info.header_offset + i + 2], "little")
                           for i in (26, 28))  # the local header's, which may differ from the directory's
    start = info.header_offset + 30 + name_len + extra_len
    blob[start:start + len(data)] = data  # same member size: the archive's directory stays valid
    path.write_bytes(bytes(blob))
