"""The error contract of the command-line apps: one ``error:`` line, exit status 2, no traceback.

Every app in ``scripts/`` wraps its Hydra task function in :func:`one_line_errors`. A
user-facing error (:class:`learn.config.UserError` and its subclasses: bad config, bad input
file, corrupted dataset, unreachable tracking store, full disk), an OmegaConf type error, a
Hydra instantiation error caused by one of these, or an operating-system error (permission
denied, disk full, read-only file system) prints ``error: <one line>`` on stderr and exits with
status 2. Anything else is a bug and keeps its traceback.

>>> from learn.config import ConfigError
>>> error_message(ConfigError("n_traces must be >= 1, got 0"))
'n_traces must be >= 1, got 0'
>>> error_message(PermissionError(13, "Permission denied", "/ro/out.csv"))
'/ro/out.csv: Permission denied'
>>> error_message(KeyError("a bug")) is None
True
"""

from __future__ import annotations

import errno
import functools
import sys

from .config import UserError

__all__ = ["EXIT_USER_ERROR", "error_message", "one_line_errors"]

#: Exit status of every user-facing error.
EXIT_USER_ERROR = 2

_HINTS = {errno.ENOSPC: "no space left on the device (free some space or choose another directory)",
          errno.EDQUOT: "disk quota exceeded", errno.EROFS: "read-only file system",
          errno.EACCES: "Permission denied", errno.EPERM: "Operation not permitted"}


def _first_line(text: str) -> str:
    lines = [line.strip() for line in str(text).splitlines() if line.strip()]
    return lines[0] if lines else ""


def error_message(exc: BaseException) -> str | None:
    """The one-line message of a user-facing error, or None for anything else (a bug)."""
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, UserError):
            return _first_line(exc) or type(exc).__name__
        if isinstance(exc, OmegaConfBaseException):
            key = getattr(exc, "full_key", None)
            line = _first_line(exc)
            return f"{line} (key {key})" if key and str(key) not in line else line
        if isinstance(exc, OSError):
            what = _HINTS.get(exc.errno, exc.strerror) or _first_line(exc)
            return f"{exc.filename}: {what}" if exc.filename else f"{what}"
        if not isinstance(exc, HydraException):
            return None
        exc = exc.__cause__  # an instantiation error wraps the target's own error
    return None


def one_line_errors(fn):
    """Decorator of an app's main function: user-facing errors -> ``error: ...`` and exit 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except Exception as exc:
            msg = error_message(exc)
            if msg is None:
                raise
            print(f"error: {msg}", file=sys.stderr, flush=True)
            raise SystemExit(EXIT_USER_ERROR) from None

    return wrapper
