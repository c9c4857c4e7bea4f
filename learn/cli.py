"""The error contract of the command-line apps: one ``error:`` line, exit status 2, no traceback.

Every app (:mod:`learn.apps`, run as ``treadwear-<app>`` or ``python scripts/<app>.py``) is a
Hydra task function under :func:`hydra_app`: a mistake Hydra finds while composing the config
(an unknown key, a bad override, a missing config option) is one ``error:`` line and exit
status 2, and the task function itself runs under :func:`one_line_errors`. A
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
import importlib.util
import os
import re
import sys

from .config import UserError

__all__ = ["EXIT_USER_ERROR", "error_message", "one_line_errors", "hydra_app", "composition_message",
           "EXTRAS", "missing_extra", "require"]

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


#: The optional extras of the package and modules each installs (pyproject.toml, checked in
#: tests/test_packaging.py). A command whose extra is missing says which one to install.
EXTRAS = {"train": ("torch", "lightning", "torchmetrics", "mlflow", "matplotlib"),
          "export": ("onnx", "onnxscript", "skl2onnx"),
          "cluster": ("hydra_plugins.hydra_submitit_launcher",),
          "sweep": ("hydra_plugins.hydra_optuna_sweeper",)}
#: Hydra plugins named in a composition error, and the extra that installs them.
_PLUGIN_HINTS = {"submitit": "cluster", "optuna": "sweep"}


def _installed(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a parent package is missing
        return False


def missing_extra(*modules: str) -> str | None:
    """The one-line message naming the extras that would install the missing ``modules``, or None."""
    missing = [m for m in modules if not _installed(m)]
    if not missing:
        return None
    extras = sorted({e for m in missing for e, mods in EXTRAS.items() if m in mods})
    if not extras:
        return f"{', '.join(missing)} not installed"
    spec = ",".join(extras)
    word = "extra" if len(extras) == 1 else "extras"
    return (f"needs the [{spec}] {word} ({', '.join(missing)} not installed): "
            f"pip install 'treadwear[{spec}]'")


def require(command: str, *modules: str) -> None:
    """Exit 2 with one line (``error: <command> needs the [train] extra ...``) unless every module
    of ``modules`` is installed. Checked with ``find_spec``: nothing is imported."""
    msg = missing_extra(*modules)
    if msg is not None:
        print(f"error: {command} {msg}", file=sys.stderr, flush=True)
        raise SystemExit(EXIT_USER_ERROR)


def composition_message(exc: BaseException) -> str:
    """One line from a Hydra composition error: its message, the cause's, the available options.

    >>> from hydra.errors import MissingConfigException
    >>> composition_message(MissingConfigException(
    ...     "In 'train': Could not find 'model/nope'\\n\\nAvailable options in 'model':\\n\\tcnn\\n\\tridge\\n"
    ...     "Config search path:\\n\\tprovider=main, path=file:///conf", missing_cfg_file="model/nope"))
    "In 'train': Could not find 'model/nope' (available options in 'model': cnn, ridge)"
    """
    text = str(exc)
    lines, options, where = [], [], None
    for raw in text.splitlines():
        line = raw.strip()
        if not line:
            continue
        if line.startswith(("Config search path", "provider=", "See https://", "full_key:", "object_type=",
                            "reference_type=")):
            continue
        m = re.match(r"Available options in '([^']*)':", line)
        if m:
            where = m.group(1)
        elif where is not None and raw.startswith("\t"):
            options.append(line)
        else:
            lines.append(line)
    head, rest = (lines[0], lines[1:]) if lines else (type(exc).__name__, [])
    cause = exc.__cause__
    if cause is not None and "$" not in str(cause):  # the OmegaConf error behind it: what is wrong
        first = next((ln.strip() for ln in str(cause).splitlines() if ln.strip()), "")
        key = getattr(cause, "full_key", None)
        if first and first not in head:
            head = f"{head.rstrip('.')}: {first}"
        if key and f"'{key}'" not in head and f"{key}=" not in head:
            head += f" (key {key})"
    msg = ". ".join([head.rstrip("."), *rest]) if rest else head
    if where is not None:
        msg += f" (available options in '{where}': {', '.join(options) if options else 'none'})"
    plugin = next((extra for word, extra in _PLUGIN_HINTS.items() if word in text), None)
    if plugin and missing_extra(*EXTRAS[plugin]):
        msg += f"; that Hydra plugin comes with the [{plugin}] extra: pip install 'treadwear[{plugin}]'"
    return msg


#: Hydra flags that only show something: the extras are not needed for them.
_SHOW_FLAGS = ("--help", "-h", "--hydra-help", "--cfg", "-c", "--info", "-i", "--shell-completion", "-sc")


def _list_groups_only_where_shown():
    """Hydra's ``--help`` lists every config group for ``$APP_CONFIG_GROUPS`` and
    ``$HYDRA_CONFIG_GROUPS`` (about 130 deep copies of its config repository: 2-4 s) even where the
    template shows neither, as none of conf/hydra/help's do: list them only for a template that
    names them. Idempotent; Hydra's own ``get_help`` still renders the text."""
    from hydra._internal.hydra import Hydra

    if getattr(Hydra.get_help, "_lists_only_where_shown", False):
        return
    get_help = Hydra.get_help

    @functools.wraps(get_help)
    def lazy(self, help_cfg, cfg, args_parser, resolve):
        if "CONFIG_GROUPS" in str(help_cfg.template):
            return get_help(self, help_cfg, cfg, args_parser, resolve)
        self.format_config_groups = lambda *args, **kwargs: ""  # shadows the method on this instance
        try:
            return get_help(self, help_cfg, cfg, args_parser, resolve)
        finally:
            del self.format_config_groups

    lazy._lists_only_where_shown = True
    Hydra.get_help = lazy


def hydra_app(config_name: str, *, config_path: str | None = ..., command: str | None = None,
              requires: tuple[str, ...] = ()):
    """``hydra.main`` (version base 1.3, the configs of :data:`learn.config.CONF_DIR`) with the
    error contract: the decorated task function runs under :func:`one_line_errors`, and an error
    that Hydra raises before it runs (composition, overrides, ``--help`` of a bad override) prints
    ``error: <one line>`` and exits 2. ``config_path=None`` searches only Hydra's ConfigStore.
    With ``HYDRA_FULL_ERROR=1`` in the environment every error keeps its traceback. The modules
    ``requires`` are checked first (:func:`require`; not for ``--help``, ``--cfg``, ``--info``), so
    that a missing extra stops the command before Hydra makes its run directory.

    The returned ``main()`` takes its arguments from ``sys.argv`` like every Hydra app
    (``main(cfg)`` runs the task function on a composed config).
    """

    def decorate(task):
        import hydra

        from .config import CONF_DIR

        path = str(CONF_DIR) if config_path is ... else config_path
        checked = one_line_errors(task)

        @functools.wraps(task)  # Hydra names the job after the task function's module
        def marked(cfg):
            try:
                return checked(cfg)
            except Exception as exc:  # a bug of the task: not a composition error
                exc.__treadwear_task_error__ = True
                raise

        hydra_main = hydra.main(version_base="1.3", config_path=path, config_name=config_name)(marked)

        @functools.wraps(task)
        def main(cfg_passthrough=None):
            if cfg_passthrough is not None:  # a composed config, as hydra.main allows
                return checked(cfg_passthrough)
            name = command or os.path.basename(sys.argv[0] or "app")
            if requires and not any(a in _SHOW_FLAGS for a in sys.argv[1:]):
                require(name, *requires)
            if any(a in ("--help", "-h") for a in sys.argv[1:]):
                _list_groups_only_where_shown()
            user_full = os.environ.get("HYDRA_FULL_ERROR") == "1"
            os.environ["HYDRA_FULL_ERROR"] = "1"  # Hydra re-raises instead of printing and exit 1
            try:
                return hydra_main()
            except BrokenPipeError:  # `treadwear-x --help | head`: the reader left, no traceback
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
                raise SystemExit(1) from None
            except Exception as exc:
                from hydra.errors import HydraException
                from omegaconf.errors import OmegaConfBaseException

                if user_full or getattr(exc, "__treadwear_task_error__", False) or not isinstance(
                        exc, (HydraException, OmegaConfBaseException)):
                    raise
                shown = os.path.basename(sys.argv[0]) if sys.argv[0].endswith(".py") else name  # as typed
                print(f"error: {composition_message(exc)} (see {shown} --help)", file=sys.stderr, flush=True)
                raise SystemExit(EXIT_USER_ERROR) from None
            finally:
                if not user_full:
                    os.environ.pop("HYDRA_FULL_ERROR", None)

        return main

    return decorate
