"""Wear-aware flexible ring model of an intelligent tyre (Wang et al., Sensors 2025, 25, 2490).

doi:10.3390/s25082490. Public entry points: :class:`TireParameters` (with the model switches
``contact``, ``footprint``, ``tread_shear`` and ``tread_stiffness``), :func:`tire_from_config`,
:func:`ring_response`, :func:`point_load_response`, :func:`simulate_batch`,
:func:`simulate_batch_at_force` (a demanded F_x instead of a slip ratio), :func:`simulate`,
:func:`footprint_profile`, :func:`footprint_shape` and the Eq. 60 identification helpers. SI
units throughout; ``docs/physics.md`` states the
model, its conventions and the source of every default.
"""

from .footprint import footprint_shape
from .identification import identify_foundation_stiffness, zeroth_order_frequencies
from .parameters import CONFIG_KEYS, PAPER_205_55R16, PAPER_EXACT, TireParameters, tire_from_config
from .profile import FootprintProfile, footprint_profile
from .ring import RingResponse, point_load_response, ring_response
from .simulate import OperatingCondition, SimulationResult, simulate, simulate_batch, simulate_batch_at_force

__all__ = [
    "TireParameters",
    "PAPER_205_55R16",
    "PAPER_EXACT",
    "CONFIG_KEYS",
    "tire_from_config",
    "footprint_shape",
    "FootprintProfile",
    "footprint_profile",
    "RingResponse",
    "ring_response",
    "point_load_response",
    "OperatingCondition",
    "SimulationResult",
    "simulate",
    "simulate_batch",
    "simulate_batch_at_force",
    "zeroth_order_frequencies",
    "identify_foundation_stiffness",
]
