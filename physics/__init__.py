"""Wear-aware flexible ring model of an intelligent tyre (Wang et al., Sensors 2025, 25, 2490).

Public entry points: :class:`TireParameters`, :func:`ring_response`,
:func:`point_load_response`, :func:`simulate_batch`, :func:`simulate`, and the Eq. 60
identification helpers. SI units throughout; ``docs/physics.md`` states the conventions.
"""

from .identification import identify_foundation_stiffness, zeroth_order_frequencies
from .parameters import PAPER_205_55R16, TireParameters
from .ring import RingResponse, point_load_response, ring_response
from .simulate import OperatingCondition, SimulationResult, simulate, simulate_batch

__all__ = [
    "TireParameters",
    "PAPER_205_55R16",
    "RingResponse",
    "ring_response",
    "point_load_response",
    "OperatingCondition",
    "SimulationResult",
    "simulate",
    "simulate_batch",
    "zeroth_order_frequencies",
    "identify_foundation_stiffness",
]
