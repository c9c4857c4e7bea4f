"""Splits of a dataset by tread-wear level.

Random splits of traces put traces of every wear level into training and inflate test scores:
a model only has to recognise a level it has already seen. The honest test holds whole levels
out. A :class:`WearLevelSplit` names its held-out sets, each a list of wear levels [mm]:

``interpolation``
    Inner levels (e.g. 1.5, 3.0 and 4.5 mm) that training never sees; the model has to
    interpolate between the neighbouring training levels.
``extrapolation``
    The most worn level (6.0 mm), beyond every training level.

Every trace of a held-out level is removed before anything else happens; the validation set
used for early stopping and checkpoint selection is a seeded, per-level stratified share of the
*remaining* (training-level) traces, so no held-out trace reaches training or model selection.
:meth:`WearLevelSplit.leave_one_level_out` yields the leave-one-level-out folds of the training
levels for cross-validating the feature models.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..config import ConfigError

__all__ = ["WearLevelSplit", "SplitIndices", "wear_levels_mm"]

_LEVEL_DECIMALS = 3  # wear levels are compared after rounding to 1 um


def wear_levels_mm(wear_mm) -> np.ndarray:
    """Wear [mm] rounded to the level grid used for comparisons (1 um)."""
    return np.round(np.asarray(wear_mm, dtype=float), _LEVEL_DECIMALS)


@dataclass(frozen=True)
class SplitIndices:
    """Trace indices (sorted, int64) of one split of a dataset.

    Attributes
    ----------
    train, val : ndarray
        Training traces and the early-stopping / model-selection traces, both from the
        training levels only.
    heldout : dict[str, ndarray]
        Traces of each named held-out set.
    heldout_levels_mm : dict[str, tuple[float, ...]]
        The wear levels [mm] of each held-out set.
    train_levels_mm : tuple[float, ...]
        The wear levels [mm] that training sees.
    """

    train: np.ndarray
    val: np.ndarray
    heldout: dict[str, np.ndarray]
    heldout_levels_mm: dict[str, tuple[float, ...]]
    train_levels_mm: tuple[float, ...]


@dataclass(frozen=True)
class WearLevelSplit:
    """Held-out wear levels plus a seeded validation share of the training levels.

    Parameters
    ----------
    heldout : mapping of str to sequence of float
        Held-out set name -> wear levels [mm] (e.g. ``{"interpolation": [1.5, 3.0, 4.5],
        "extrapolation": [6.0]}``). Sets must be disjoint and non-empty.
    val_fraction : float
        Share of each training level's traces used for validation, in (0, 0.5].
    seed : int
        Seed of the validation draw.
    name : str
        Name of the split (logged with the run).
    """

    heldout: Mapping[str, Sequence[float]] = field(
        default_factory=lambda: {"interpolation": (1.5, 3.0, 4.5), "extrapolation": (6.0,)})
    val_fraction: float = 0.1
    seed: int = 0
    name: str = "wear_levels"

    def __post_init__(self):
        if not isinstance(self.heldout, Mapping) or not self.heldout:
            raise ConfigError("heldout must be a non-empty mapping of set name -> wear levels [mm]")
        levels = {}
        seen = {}
        for set_name, lv in self.heldout.items():
            lv = tuple(float(x) for x in (lv if isinstance(lv, Sequence | np.ndarray) else [lv]))
            if not lv:
                raise ConfigError(f"heldout.{set_name} must list at least one wear level [mm]")
            if any(not np.isfinite(x) or x < 0 for x in lv):
                raise ConfigError(f"heldout.{set_name} wear levels must be finite and >= 0 mm, got {lv}")
            for x in wear_levels_mm(lv):
                if x in seen:
                    raise ConfigError(
                        f"wear level {x} mm is in both heldout.{seen[x]} and heldout.{set_name}")
                seen[float(x)] = set_name
            levels[str(set_name)] = tuple(float(x) for x in wear_levels_mm(lv))
        object.__setattr__(self, "heldout", levels)
        if not (0 < float(self.val_fraction) <= 0.5):
            raise ConfigError(f"val_fraction must lie in (0, 0.5], got {self.val_fraction!r}")

    @property
    def heldout_levels(self) -> set[float]:
        """Every held-out wear level [mm]."""
        return {x for lv in self.heldout.values() for x in lv}

    def split(self, wear_mm) -> SplitIndices:
        """Indices of train / val / held-out traces for per-trace wear values ``wear_mm`` [mm].

        Raises
        ------
        ValueError
            If a held-out level has no trace in the data, or fewer than two training levels
            remain (no interpolation possible).
        """
        w = wear_levels_mm(wear_mm)
        if w.ndim != 1 or w.size == 0:
            raise ValueError("wear_mm must be a non-empty 1-D array [mm]")
        present = set(np.unique(w).tolist())
        for set_name, lv in self.heldout.items():
            missing = [x for x in lv if x not in present]
            if missing:
                raise ConfigError(
                    f"heldout.{set_name} levels {missing} mm have no trace; dataset levels are "
                    f"{sorted(present)} mm")
        held = np.isin(w, sorted(self.heldout_levels))
        train_levels = sorted(present - self.heldout_levels)
        if len(train_levels) < 2:
            raise ConfigError(
                f"at least two training wear levels must remain, got {train_levels} mm; "
                "hold out fewer levels")
        self._check_names(train_levels)
        rng = np.random.default_rng(self.seed)
        val_mask = np.zeros(w.size, bool)
        for x in train_levels:  # stratified: the same share of every training level
            idx = np.flatnonzero(w == x)
            n_val = int(round(self.val_fraction * idx.size))
            if idx.size >= 2:
                n_val = min(max(n_val, 1), idx.size - 1)
                val_mask[rng.choice(idx, n_val, replace=False)] = True
        train = np.flatnonzero(~held & ~val_mask)
        val = np.flatnonzero(~held & val_mask)
        heldout = {k: np.flatnonzero(np.isin(w, lv)) for k, lv in self.heldout.items()}
        return SplitIndices(train=train, val=val, heldout=heldout,
                            heldout_levels_mm=dict(self.heldout),
                            train_levels_mm=tuple(train_levels))

    def _check_names(self, train_levels) -> None:
        """The named sets are what the module doc says they are, else their reports mislabel them:
        ``interpolation`` inside the open range of the training levels, ``extrapolation`` outside."""
        lo, hi = train_levels[0], train_levels[-1]
        for set_name, inside in (("interpolation", True), ("extrapolation", False)):
            bad = [x for x in self.heldout.get(set_name, ()) if (lo < x < hi) != inside]
            if bad:
                where = "inside" if inside else "outside"
                raise ConfigError(
                    f"split.heldout.{set_name} levels {bad} mm must lie {where} the training range "
                    f"({lo:g}, {hi:g}) mm of the remaining levels {train_levels} mm")

    def leave_one_level_out(self, wear_mm, indices) -> Iterator[tuple[float, np.ndarray, np.ndarray]]:
        """Leave-one-level-out folds over the training levels among ``indices``.

        Yields ``(level_mm, fit_indices, test_indices)`` with dataset indices; the first and
        last training levels are skipped (they would be extrapolation folds, a different test).
        Held-out levels never appear: ``indices`` are checked against them.
        """
        idx = np.asarray(indices, dtype=np.int64)
        w = wear_levels_mm(np.asarray(wear_mm)[idx])
        if np.isin(w, sorted(self.heldout_levels)).any():
            raise ValueError("leave_one_level_out got traces of a held-out level")
        levels = np.unique(w)
        for x in levels[1:-1]:
            test = w == x
            yield float(x), idx[~test], idx[test]
