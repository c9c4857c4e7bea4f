"""Helpers shared by the tests (``runs``: tiny run directories and one export)."""

from pathlib import Path

#: The repository root.
ROOT = Path(__file__).resolve().parents[2]
