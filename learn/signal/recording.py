"""Gauge recordings: a ``.npz`` file or the drives of a stream dataset, read in chunks and segmented.

A recording ``.npz`` holds ``signal`` (1-D strain [-], NaN where samples were lost),
``sample_rate_Hz``, ``pressure_kPa`` (the drive's inflation pressure), optionally ``speed_kmh``
(a speed channel, one value per sample [km/h]), ``drive_id`` and ``adc_full_scale`` (the ADC's
range [-]: samples there are saturated). A directory is a drive dataset made with ``stream``:
one recording per drive. Arrays are read in chunks (an ``.npz`` member is never loaded whole).

:func:`segment` runs :class:`learn.signal.FrontEnd` over a recording and refuses a bad one with a
:class:`RecordingError` naming the problem: a rate outside [2 kHz, 1 MHz] (a contact pulse lasts
about 2 ms at 150 km/h), a pressure outside the physical range, a signal that is not strain [-]
(|value| > 0.1: microstrain or percent), inverted pulses, no finite sample, no contact passage,
or no usable revolution (e.g. all clipped at the ADC range).
"""

from __future__ import annotations

import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..config import UserError
from ..io import CORRUPT_ARCHIVE_ERRORS as _CORRUPT
from ..targets import MAX_ABS_STRAIN, PHYSICAL_LIMITS
from .segment import REASONS, FrontEnd, Segmented
from .settings import FrontEndSettings

__all__ = ["RecordingError", "Recording", "is_recording", "open_recordings", "segment", "MIN_RATE_HZ", "pulse_levels",
           "INVERTED_RATIO"]

#: Lowest sample rate the front end accepts [Hz].
MIN_RATE_HZ = 2000.0
CHUNK = 1 << 18
_MAGIC = b"\x93NUMPY"


class RecordingError(UserError, ValueError):
    """A recording that cannot be segmented; the message names the file and the problem."""


@dataclass
class Recording:
    """One gauge signal and what is known about it (``truth``: the true revolutions, for stream datasets)."""

    source: str
    drive_id: int
    sample_rate_Hz: float
    pressure_kPa: float
    n_samples: int
    reader: object
    full_scale: float | None = None
    truth: pd.DataFrame | None = None

    def chunks(self, size: int = CHUNK) -> Iterator[tuple[np.ndarray, np.ndarray | None]]:
        """``(signal, speed or None)`` in consecutive chunks of ``size`` samples."""
        return self.reader(size)


def is_recording(path) -> bool:
    """A directory (stream dataset) or an ``.npz`` with a ``signal`` array."""
    path = Path(path)
    if path.is_dir():
        return True
    if path.suffix != ".npz" or not path.is_file():
        return False
    try:
        with zipfile.ZipFile(path) as z:
            return "signal.npy" in z.namelist()
    except (zipfile.BadZipFile, OSError):
        return False


def open_recordings(path) -> list[Recording]:
    """The recordings of ``path``: one for an ``.npz``, one per drive of a stream dataset."""
    path = Path(path)
    if path.is_dir():
        from ..dataset.reader import open_streams

        streams = open_streams(path)
        full = streams.model.adc_range_ue * 1e-6
        out = []
        for d in streams.drive_ids:
            s = streams.drive(d)
            out.append(Recording(f"drive {d} of {path}", d, s.sample_rate_Hz, s.pressure_kPa, len(s.signal),
                                 lambda size, s=s: ((x, None) for x in s.chunks(size)), full, s.revolutions))
        return out
    return [_npz(path)]


def _npz(path: Path) -> Recording:
    src = f"input={str(path)!r}"
    try:
        z = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise RecordingError(f"{src} is not a readable .npz archive ({exc})") from None
    names = {n[:-4] for n in z.namelist() if n.endswith(".npy")}
    for key in ("signal", "sample_rate_Hz", "pressure_kPa"):
        if key not in names:
            raise RecordingError(f"{src}: a recording needs {key!r} (signal: 1-D strain [-], sample_rate_Hz [Hz], "
                                 f"pressure_kPa [kPa]); found {sorted(names)}")
    shape, dtype = _header(z, "signal", src)
    if len(shape) != 1 or shape[0] < 1 or dtype.kind not in "fiu":
        raise RecordingError(f"{src}: signal must be a 1-D numeric array of samples, got {dtype} {shape}")
    if "speed_kmh" in names:
        s_shape, s_dtype = _header(z, "speed_kmh", src)
        if s_shape != shape or s_dtype.kind not in "fiu":
            raise RecordingError(f"{src}: speed_kmh must be a numeric channel with one value per sample "
                                 f"{shape}, got {s_dtype} {s_shape}")
    scalar = {k: _scalar(z, k, src) for k in ("sample_rate_Hz", "pressure_kPa", "drive_id", "adc_full_scale")
              if k in names}

    def read(size):
        streams = {k: _member(z, k) for k in ("signal", "speed_kmh") if k in names}
        try:
            for a in range(0, shape[0], size):
                rows = min(size, shape[0] - a)
                x = {k: _read(f, dt, rows, src, k) for k, (f, dt) in streams.items()}
                yield x["signal"], x.get("speed_kmh")
        finally:
            for f, _ in streams.values():
                f.close()

    full = scalar.get("adc_full_scale")
    return Recording(src, _drive_id(scalar.get("drive_id", 0), src), float(scalar["sample_rate_Hz"]),
                     float(scalar["pressure_kPa"]), int(shape[0]), read, None if full is None else float(full))


def _drive_id(value, src) -> int:
    """A whole number: int() would fail on NaN / inf and silently truncate 3.7 to drive 3."""
    if isinstance(value, int):
        return value
    if not np.isfinite(value) or value != int(value):
        raise RecordingError(f"{src}: drive_id must be a finite whole number (an integer), got {value!r}")
    return int(value)


def _header(z, key, src, expected: str = "a plain numeric array"):
    try:
        with z.open(f"{key}.npy") as f:
            version = np.lib.format.read_magic(f)
            read = np.lib.format.read_array_header_2_0 if version[0] >= 2 else np.lib.format.read_array_header_1_0
            shape, fortran, dtype = read(f)
    except (*_CORRUPT, ValueError, SyntaxError) as exc:
        raise RecordingError(f"{src}: array {key!r} cannot be read ({type(exc).__name__}: {exc})") from None
    if dtype.hasobject or fortran and len(shape) > 1:
        raise RecordingError(f"{src}: array {key!r} must be {expected}"
                             f"{', got dtype object (Python objects are never unpickled)' if dtype.hasobject else ''}")
    return shape, dtype


def _scalar(z, key, src) -> float | int:
    """One number (an int stays an int: a drive id of 2**53 + 1 is not rounded)."""
    _header(z, key, src, "one number (numpy dtype int or float)")
    try:
        with z.open(f"{key}.npy") as f:
            a = np.lib.format.read_array(f, allow_pickle=False)
    except (*_CORRUPT, ValueError) as exc:
        raise RecordingError(f"{src}: array {key!r} cannot be read ({type(exc).__name__}: {exc})") from None
    if a.size != 1 or a.dtype.kind not in "fiu":
        raise RecordingError(f"{src}: {key} must be one number, got {a.dtype} {a.shape}")
    return a.reshape(-1)[0].item()


def _member(z, key):
    f = z.open(f"{key}.npy")
    version = np.lib.format.read_magic(f)
    _, _, dtype = (np.lib.format.read_array_header_2_0 if version[0] >= 2 else np.lib.format.read_array_header_1_0)(f)
    return f, dtype


def _read(f, dtype, rows, src, key):
    try:
        buf = f.read(rows * dtype.itemsize)
    except _CORRUPT as exc:
        raise RecordingError(f"{src}: array {key!r} cannot be read ({type(exc).__name__}: {exc}); the archive "
                             "is corrupted") from None
    if len(buf) != rows * dtype.itemsize:
        raise RecordingError(f"{src}: array {key!r} ends early (truncated archive)")
    return np.frombuffer(buf, dtype=dtype).astype(np.float64)


def _check(rec: Recording) -> None:
    rate = rec.sample_rate_Hz
    if not np.isfinite(rate) or not MIN_RATE_HZ <= rate <= 1e6:
        raise RecordingError(f"{rec.source}: sample_rate_Hz = {rate:g} Hz must lie in [{MIN_RATE_HZ:g}, 1e6] Hz "
                             "(a contact pulse lasts ~2 ms at 150 km/h and needs several samples)")
    lo, hi = PHYSICAL_LIMITS["pressure_kPa"]
    if not np.isfinite(rec.pressure_kPa) or not lo <= rec.pressure_kPa <= hi:
        raise RecordingError(f"{rec.source}: pressure_kPa = {rec.pressure_kPa:g} must lie in [{lo:g}, {hi:g}] kPa "
                             "(gauge inflation pressure; Pa or bar given?)")
    full = rec.full_scale
    if full is not None and not (np.isfinite(full) and 0 < full <= 1):
        raise RecordingError(f"{rec.source}: adc_full_scale = {full:g} must lie in (0, 1] (the ADC's range as strain "
                             "[-], e.g. 0.005 for 5000 microstrain; leave it out when unknown)")


#: Pulses point down (the gauge's sign inverted) when the dip below the baseline exceeds this times the peak.
INVERTED_RATIO = 1.5


def pulse_levels(x, axis=None):
    """(peak above, dip below) the baseline (median) [-], robust to spikes (99.9 / 0.1 percentiles)."""
    base = np.median(x, axis=axis)
    return np.percentile(x, 99.9, axis=axis) - base, base - np.percentile(x, 0.1, axis=axis)


def _check_chunk(rec: Recording, x: np.ndarray, settings: FrontEndSettings) -> bool:
    """Refuse a unit slip or inverted pulses in a chunk; True once a chunk showed real pulses."""
    good = x[np.isfinite(x)]
    if good.size == 0:
        return False
    peak = float(np.abs(good).max())
    if peak > MAX_ABS_STRAIN:
        hint = "percent (divide by 100)" if peak <= 2 else "millistrain (divide by 1e3)" if peak <= 100 else \
            "microstrain (divide by 1e6)"
        raise RecordingError(f"{rec.source}: signal must be strain [-] with |signal| <= {MAX_ABS_STRAIN:g}, got "
                             f"max |signal| {peak:g}: looks like {hint}")
    up, down = (float(v) for v in pulse_levels(good))
    if max(up, down) < settings.min_level_ue * 1e-6:
        return False
    if down > INVERTED_RATIO * up:
        raise RecordingError(f"{rec.source}: the contact pulses are negative ({-down:.3g} against {up:.3g} above the "
                             "baseline): the gauge's sign is inverted (tension is positive); multiply the signal by -1")
    return True


def segment(rec: Recording, n_angles: int, settings: FrontEndSettings | None = None,
            chunk: int = CHUNK) -> Segmented:
    """Check ``rec``, run the front end over it chunk by chunk, and refuse it if nothing is usable."""
    settings = settings or FrontEndSettings()
    _check(rec)
    fe = FrontEnd(rec.sample_rate_Hz, n_angles, settings, rec.full_scale)
    seen_pulses, finite = False, 0
    for x, v in rec.chunks(chunk):
        if not seen_pulses:
            seen_pulses = _check_chunk(rec, x, settings)
        finite += int(np.isfinite(x).sum())
        fe.feed(x, v)
    out = fe.finish()
    if finite == 0:
        raise RecordingError(f"{rec.source}: the signal holds no finite sample ({rec.n_samples} samples, all lost)")
    rep = out.report
    if rep["n_revolutions_found"] == 0:
        raise RecordingError(f"{rec.source}: no contact passage found in {rep['duration_s']:.1f} s (no pulse of "
                             f">= {settings.min_level_ue:g} microstrain lasting {settings.min_pulse_s * 1e3:g} ms or "
                             "more: a standing wheel, or not a tyre gauge signal)")
    if rep["n_revolutions_used"] == 0:
        why = ", ".join(f"{r} {rep['dropped'][r]}" for r in REASONS if rep["dropped"][r])
        raise RecordingError(f"{rec.source}: no usable revolution: {rep['n_revolutions_found']} found, all dropped "
                             f"({why})")
    return out
