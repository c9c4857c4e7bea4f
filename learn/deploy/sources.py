"""Prediction input files read in batches of traces: memory does not grow with the file.

:func:`open_inputs` reads only a file's layout: the ``.npy`` headers inside an ``.npz`` (an
array is never loaded whole: each batch is read from its archive member, stored or deflated),
or the header of a table. :meth:`InputSource.batches` then yields ``(first trace, arrays)``
with the arrays of :func:`learn.deploy.inputs.validate_inputs`, ``size`` traces at a time.
Every problem raises :class:`learn.deploy.inputs.PredictInputError` naming the file.

A Fortran-ordered ``strain`` array (rare: ``np.asfortranarray`` before saving) is read whole.
"""

from __future__ import annotations

import zipfile
import zlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd

from ..config import UserError
from ..io import CORRUPT_ARCHIVE_ERRORS as _CORRUPT
from ..targets import KNOWN_INPUTS, TARGETS

__all__ = ["PredictInputError", "InputSource", "open_inputs", "read_columns", "strain_columns", "INPUT_SUFFIXES"]

INPUT_SUFFIXES = (".npz", ".csv", ".parquet")
#: Table columns read as text, never as numbers (:func:`read_columns`).
ID_COLUMNS = ("drive_id", "tyre_id")
_NA = ["", "nan", "NaN", "NA", "N/A", "null", "NULL"]  # a missing number in a table (installed_depth_mm: new)

_PER_TRACE = ("strain", *KNOWN_INPUTS, *TARGETS)  # arrays read batch by batch
_NPY_MAGIC = b"\x93NUMPY"


class PredictInputError(UserError, ValueError):
    """An input file, array or model path that cannot be used (message says which and why)."""


def _bad(msg):
    raise PredictInputError(msg)


def _name(exc) -> str:
    return "zlib.error" if isinstance(exc, zlib.error) else type(exc).__name__


def _ranges(prefix: str, numbers: list[int]) -> str:
    """``strain_400..strain_499, strain_7`` for the sorted ``numbers``."""
    parts, start = [], None
    for i, x in enumerate(numbers):
        if start is None:
            start = x
        if i + 1 == len(numbers) or numbers[i + 1] != x + 1:
            parts.append(f"{prefix}{start}" if start == x else f"{prefix}{start}..{prefix}{x}")
            start = None
    return ", ".join(parts[:6]) + (f" and {len(parts) - 6} more range(s)" if len(parts) > 6 else "")


def strain_columns(columns, source: str) -> list:
    """The ``strain_k`` columns of a table in angle order; refuse any set but ``strain_0..strain_{K-1}``."""
    found = [c for c in columns if str(c).startswith("strain_")]
    index, extra = {}, []
    for c in found:
        tail = str(c)[len("strain_"):]
        if tail.isdigit() and str(int(tail)) == tail:
            index[int(tail)] = c
        else:
            extra.append(str(c))
    k = max(index) + 1 if index else 0
    missing = sorted(set(range(k)) - set(index))
    if missing or extra:
        what = ([f"missing {_ranges('strain_', missing)}"] if missing else []) + \
               ([f"unexpected {', '.join(extra[:5])}{' ...' if len(extra) > 5 else ''}"] if extra else [])
        _bad(f"{source}: strain columns must be exactly strain_0 .. strain_<K-1>, one per angle of a uniform "
             f"revolution; {'; '.join(what)}")
    return [index[i] for i in range(k)]


class InputSource:
    """An opened input file; ``n_traces`` is None for a CSV until it has been read once."""

    path: Path
    n_traces: int | None = None

    @property
    def source(self) -> str:
        return f"input={str(self.path)!r}"

    def batches(self, size: int) -> Iterator[tuple[int, dict]]:  # pragma: no cover - abstract
        raise NotImplementedError

    def read_all(self) -> dict:
        """Every trace in one dict of arrays (for small files and the in-memory API)."""
        parts = [data for _, data in self.batches(1 << 40)]
        if not parts:
            return {}
        if len(parts) == 1:
            return parts[0]
        return {k: (np.concatenate([p[k] for p in parts]) if np.ndim(parts[0][k]) and k != "phi_rad"
                    else parts[0][k]) for k in parts[0]}


class _Npz(InputSource):
    def __init__(self, path: Path):
        self.path = path
        with open(path, "rb") as f:
            magic = f.read(len(_NPY_MAGIC))
        if magic == _NPY_MAGIC:
            _bad(f"{self.source} holds a single array, not an .npz archive of named arrays "
                 "(strain, pressure_kPa, speed_kmh)")
        try:
            self._zip = zipfile.ZipFile(path)
        except (zipfile.BadZipFile, OSError, EOFError) as exc:
            _bad(f"{self.source} is not a readable .npz archive (truncated, or not a zip file: {exc})")
        members = {n[:-4]: n for n in self._zip.namelist() if n.endswith(".npy")}
        self.found = sorted(members)
        self.members, self.headers = {}, {}
        for key in (*_PER_TRACE, "phi_rad"):
            if key in members:
                self.members[key] = members[key]
                self.headers[key] = self._header(key)
        self._check_layout()

    def _header(self, key, expected: str = "numeric (dtype float or int): numeric arrays never hold objects"):
        try:
            with self._zip.open(self.members[key]) as f:
                version = np.lib.format.read_magic(f)
                read = np.lib.format.read_array_header_2_0 if version[0] >= 2 else np.lib.format.read_array_header_1_0
                shape, fortran, dtype = read(f)
        except _CORRUPT as exc:
            _bad(f"{self.source}: array {key!r} cannot be read ({_name(exc)}: {exc}); truncated or corrupted archive")
        except (ValueError, SyntaxError) as exc:
            _bad(f"{self.source} is not an .npz archive of numeric arrays (array {key!r}: "
                 f"{type(exc).__name__}: {exc})")
        if dtype.hasobject:
            _bad(f"{self.source}: array {key!r} holds Python objects (dtype object, never unpickled); it must be "
                 f"{expected}")
        return shape, fortran, dtype

    def _check_layout(self):
        if "strain" not in self.headers:
            _bad(f"{self.source}: no 'strain' array (N traces x K angles, dimensionless strain [-]); "
                 f"found {self.found}")
        shape, _, dtype = self.headers["strain"]
        if dtype.kind not in "fiu":
            _bad(f"strain must be a real numeric array, got dtype {dtype}")
        if len(shape) != 2 or shape[0] < 1 or shape[1] < 1:
            _bad(f"strain must be a 2-D array [N traces, K angles] with N >= 1, got shape {shape}")
        self.n_traces = n = int(shape[0])
        for key in KNOWN_INPUTS:
            if key in self.headers:
                s = self.headers[key][0]
                if s not in ((), (1,), (n,)):
                    _bad(f"{key} must have shape ({n},) to match strain's {n} traces, got {s}")
        for key in TARGETS:  # truth of another length is ignored, as any other array
            if key in self.headers and self.headers[key][0] != (n,):
                del self.headers[key]

    def _whole(self, key):
        try:
            with self._zip.open(self.members[key]) as f:
                return np.lib.format.read_array(f, allow_pickle=False)
        except (*_CORRUPT, ValueError) as exc:
            _bad(f"{self.source}: array {key!r} cannot be read ({_name(exc)}: {exc}); truncated or "
                 "corrupted archive")

    def array(self, key, expected: str):
        """The whole array ``key`` (None when absent); Python objects are refused, naming ``expected``."""
        if key not in self.found:
            return None
        self.members.setdefault(key, f"{key}.npy")
        self._header(key, expected)
        return self._whole(key)

    def batches(self, size: int):
        n = self.n_traces
        streams, whole = {}, {}
        try:
            for key, (shape, fortran, dtype) in self.headers.items():
                if key in _PER_TRACE and shape[:1] == (n,) and not fortran:
                    f = self._zip.open(self.members[key])
                    version = np.lib.format.read_magic(f)
                    (np.lib.format.read_array_header_2_0 if version[0] >= 2
                     else np.lib.format.read_array_header_1_0)(f)
                    streams[key] = (f, shape[1:], dtype)
                else:
                    whole[key] = self._whole(key)
            for start in range(0, n, size):
                rows = min(size, n - start)
                data = {k: (v[start:start + rows] if k in _PER_TRACE and v.shape[:1] == (n,) and n > 1 else v)
                        for k, v in whole.items()}
                for key, (f, tail, dtype) in streams.items():
                    nbytes = rows * int(np.prod(tail, dtype=np.int64)) * dtype.itemsize
                    try:
                        buf = f.read(nbytes)
                    except _CORRUPT as exc:
                        _bad(f"{self.source}: array {key!r} cannot be read after trace {start} "
                             f"({_name(exc)}: {exc}); the archive is corrupted")
                    if len(buf) != nbytes:
                        got = start + len(buf) // max(1, nbytes // rows)
                        _bad(f"{self.source}: array {key!r} ends after {got} of {n} traces (truncated)")
                    data[key] = np.frombuffer(buf, dtype=dtype).reshape((rows, *tail))
                yield start, data
        finally:
            for f, _, _ in streams.values():
                f.close()


class _Table(InputSource):
    def __init__(self, path: Path):
        self.path = path
        self.csv = path.suffix == ".csv"
        try:
            if self.csv:
                columns = list(pd.read_csv(path, nrows=0).columns)
            else:
                import pyarrow.parquet as pq

                self._pq = pq.ParquetFile(path)
                columns = list(self._pq.schema_arrow.names)
                self.n_traces = int(self._pq.metadata.num_rows)
        except Exception as exc:  # pandas / pyarrow raise many types for a bad file
            _bad(f"{self.source} is not a readable {path.suffix} table ({type(exc).__name__}: "
                 f"{str(exc).splitlines()[0] if str(exc) else ''})")
        self.header = columns
        self.strain = strain_columns(columns, self.source)
        self.scalars = [k for k in (*KNOWN_INPUTS, *TARGETS) if k in columns]
        self.columns = [*self.scalars, *self.strain]

    def _frames(self, size):
        try:
            if self.csv:
                yield from pd.read_csv(self.path, usecols=self.columns, chunksize=size)
            else:
                for batch in self._pq.iter_batches(batch_size=min(size, 1 << 20), columns=self.columns):
                    yield batch.to_pandas()
        except PredictInputError:
            raise
        except Exception as exc:
            _bad(f"{self.source} is not a readable {self.path.suffix} table ({type(exc).__name__}: "
                 f"{str(exc).splitlines()[0] if str(exc) else ''})")

    def batches(self, size: int):
        start = 0
        for frame in self._frames(size):
            if len(frame) == 0:
                continue
            for col in self.columns:
                if frame[col].dtype.kind not in "fiub":
                    bad = (pd.to_numeric(frame[col], errors="coerce").isna() & frame[col].notna()).to_numpy()
                    row = int(np.flatnonzero(bad)[0]) if bad.any() else 0
                    _bad(f"{self.source}: column {col} is not numeric (trace {start + row} holds "
                         f"{frame[col].iloc[row]!r})")
            data = {k: frame[k].to_numpy(np.float64) for k in self.scalars}
            if self.strain:
                data["strain"] = frame[self.strain].to_numpy(np.float64)
            yield start, data
            start += len(frame)
        if start == 0:
            _bad(f"{self.source} has a header but no data rows (0 traces)")
        self.n_traces = start


def read_columns(path, expected: dict) -> dict:
    """The arrays (``.npz``) or columns (table) of an input file named in ``expected`` (name -> the
    dtype it must have, for the message) that it has; absent ones are left out."""
    source = open_inputs(path)
    if isinstance(source, _Npz):
        arrays = {k: source.array(k, v) for k, v in expected.items()}
        return {k: v for k, v in arrays.items() if v is not None}
    present = [k for k in expected if k in source.header]
    if not present:
        return {}
    if not source.csv:  # Parquet keeps each column's type as written
        frame = pd.read_parquet(source.path, columns=present)
        return {k: frame[k].to_numpy() for k in present}
    # ids as the text written ('007' is not drive 7, 'NA' not a missing value, no DtypeWarning); the
    # numbers (odometer, installed depth) with pandas' usual NaN spellings
    ids = [k for k in present if k in ID_COLUMNS]
    frame = pd.read_csv(source.path, usecols=present, dtype={k: str for k in ids}, low_memory=False,
                        keep_default_na=False, na_values={k: _NA for k in present if k not in ids})
    return {k: frame[k].to_numpy() for k in present}


def open_inputs(path) -> InputSource:
    """Open an input file (``.npz``, ``.csv``, ``.parquet``) for batched reading (module doc)."""
    path = Path(path)
    if path.suffix not in INPUT_SUFFIXES:
        _bad(f"input={str(path)!r}: expected a file ending in {', '.join(INPUT_SUFFIXES)}")
    if not path.is_file():
        _bad(f"input={str(path)!r} does not exist")
    return _Npz(path) if path.suffix == ".npz" else _Table(path)
