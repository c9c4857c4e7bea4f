"""Configuration: where the Hydra configs live, composing them, and checking values by key.

Every generation setting passes through here before any work starts, so that a bad value fails
with ``ConfigError: sampling.load_N.min (9000) must not exceed sampling.load_N.max (7000)``
instead of deep inside a worker. Sections are plain mappings (``omegaconf`` containers are
converted by the caller with ``OmegaConf.to_container``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

__all__ = ["CONF_DIR", "compose", "UserError", "ConfigError", "check_keys", "number", "integer", "value_range",
           "boolean", "to_container"]



def _conf_dir() -> Path:
    """The Hydra configs: ``learn/conf`` in an installed wheel (``conf/`` ships as package data,
    pyproject.toml), else the checkout's top-level ``conf/`` (editable install, ``PYTHONPATH``)."""
    here = Path(__file__).resolve().parent
    packaged = here / "conf"
    return packaged if packaged.is_dir() else here.parent / "conf"


#: The project's Hydra config directory (found through the package, see :func:`_conf_dir`).
CONF_DIR = _conf_dir()


class UserError(Exception):
    """A problem with the user's input, settings, data or environment, not with the code.

    The message is one line naming the parameter (or file) and what is valid; the command-line
    apps print it as ``error: <message>`` and exit with status 2, without a traceback
    (:func:`learn.cli.one_line_errors`). Every such error of the package derives from this class.
    """


class ConfigError(UserError, ValueError):
    """A configuration value is missing, unknown or out of range; the message names the key."""


def check_keys(section: Mapping, where: str, required: set[str], optional: set[str] = frozenset()):
    """Raise if ``section`` lacks a required key or has an unknown one.

    Parameters
    ----------
    section : Mapping
        The configuration section.
    where : str
        Dotted name of the section for messages (``"sampling"``).
    required, optional : set of str
        Keys that must / may be present.
    """
    if not isinstance(section, Mapping):
        raise ConfigError(f"{where} must be a mapping, got {section!r}")
    unknown = sorted(set(section) - required - set(optional))
    if unknown:
        raise ConfigError(
            f"unknown key(s) {', '.join(f'{where}.{k}' for k in unknown)}; "
            f"valid keys of {where}: {', '.join(sorted(required | set(optional)))}"
        )
    missing = sorted(required - set(section))
    if missing:
        raise ConfigError(f"missing key(s) {', '.join(f'{where}.{k}' for k in missing)}")


def number(value, key: str, low: float = -math.inf, high: float = math.inf,
           low_open: bool = False, high_open: bool = False) -> float:
    """Return ``value`` as a float after checking that it is finite and in range.

    ``low_open`` / ``high_open`` exclude the bound itself; the message gives the interval.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{key} must be a finite number, got {value!r}")
    too_low = value <= low if low_open else value < low
    too_high = value >= high if high_open else value > high
    if too_low or too_high:
        interval = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
        raise ConfigError(f"{key} must lie in {interval}, got {value:g}")
    return float(value)


def integer(value, key: str, low: int = 0, high: int | None = None) -> int:
    """Return ``value`` as an int after checking its type and ``low <= value <= high``."""
    bound = f"[{low}, {high}]" if high is not None else f">= {low}"
    if isinstance(value, bool) or not isinstance(value, int):  # the message gives the range too
        raise ConfigError(f"{key} must be an integer {'in ' if high is not None else ''}{bound}, got {value!r}")
    if value < low or (high is not None and value > high):
        raise ConfigError(f"{key} must be {bound}, got {value}")
    return int(value)


def value_range(section, key: str, low: float = -math.inf, high: float = math.inf,
                low_open: bool = False, high_open: bool = False) -> tuple[float, float]:
    """Check a ``{min: .., max: ..}`` range and return ``(min, max)``; ``min == max`` is allowed."""
    check_keys(section, key, {"min", "max"})
    lo = number(section["min"], f"{key}.min", low, high, low_open, high_open)
    hi = number(section["max"], f"{key}.max", low, high, low_open, high_open)
    if lo > hi:
        raise ConfigError(f"{key}.min ({lo:g}) must not exceed {key}.max ({hi:g})")
    return lo, hi


def boolean(value, key: str) -> bool:
    """Return ``value`` after checking that it is ``true`` or ``false``."""
    if not isinstance(value, bool):
        raise ConfigError(f"{key} must be true or false, got {value!r}")
    return value


def to_container(cfg):
    """A Hydra / OmegaConf config as plain dicts and lists (resolved); other values unchanged."""
    from omegaconf import DictConfig, OmegaConf

    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True)
    return cfg


def compose(config_name: str, overrides=()):
    """The composed ``conf/<config_name>.yaml`` with Hydra overrides (tests, benchmarks, tools).

    Uses Hydra's compose API. Inside an already initialised Hydra (a test's ``initialize`` on
    this project's ``conf/``), that search path is used as it is.
    """
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():
        return hydra_compose(config_name=config_name, overrides=list(overrides))
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return hydra_compose(config_name=config_name, overrides=list(overrides))
