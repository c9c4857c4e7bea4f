"""Tyre parameters of the wear-aware flexible ring model.

All quantities are SI. The defaults are the paper's Table 1 (Wang et al., Sensors 2025, 25,
2490; a 205/55R16 radial tyre) plus documented values for what the paper does not give; the
source of every default is named in :class:`TireParameters`. ``docs/physics.md`` discusses them.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, fields

__all__ = ["TireParameters", "PAPER_205_55R16", "PAPER_EXACT", "PER_TRACE_FIELDS", "CONFIG_KEYS",
           "CONTACT_MODELS", "FOOTPRINT_MODELS", "TREAD_SHEAR_MODELS", "TREAD_STIFFNESS_MODELS", "tire_from_config"]

#: ``TireParameters.contact``: how the vertical contact load is found (docs/physics.md, Sec. 5).
CONTACT_MODELS = ("conforming", "prescribed")

#: ``TireParameters.footprint``: how the Unitire shape factors are set (docs/physics.md, Sec. 5).
FOOTPRINT_MODELS = ("load_dependent", "constant")
#: ``TireParameters.tread_shear``: what deflects the tread bristles (docs/physics.md, Sec. 6).
TREAD_SHEAR_MODELS = ("kinematic", "slip_only")
#: ``TireParameters.tread_stiffness``: whether k_x follows the tread depth (docs/physics.md, Sec. 6.6).
TREAD_STIFFNESS_MODELS = ("series", "constant")


@dataclass(frozen=True)
class TireParameters:
    """Parameters of the flexible ring + brush tread model [SI units].

    Table 1 of the paper (Sec. 4.1):

    R : float
        Radius of the ring's neutral line [m]. 0.3023.
    h : float
        Ring (belt package) thickness [m]. 0.006.
    b : float
        Ring width [m]. 0.189.
    l : float
        New tread (bristle) thickness [m]. 0.01076. Wear shortens the bristle: l - wear.
    y : float
        Distance from the neutral line to the inner liner, where the gauge sits [m]. 0.00315.
    k_w, k_v : float
        Radial / tangential foundation stiffness per unit ring length [N/m^2]. 9.5e5, 2.1e5
        (printed as N/m in Table 1; per unit length in ring theory).

    Not given by the paper (documented defaults):

    E : float
        Homogenised Young's modulus of the ring [Pa]. 6.0e8, i.e. E*I = 2.04 N m^2 for the
        Table 1 section; public flexible-ring codes use E*I of about 2 N m^2 for passenger tyres.
    rho : float
        Ring density [kg/m^3]. 2030, i.e. rho*b*h = 2.30 kg/m, which puts the first in-plane
        ring mode sqrt((k_v + k_w) / (2 rho A)) at 80 Hz (MF-Swift-like passenger belt).
    zeta : float
        Modal damping ratio [-] (the paper's lambda in c_n = 2 lambda sqrt(m_n k_n)). 0.04,
        the MF-Swift belt damping order of magnitude.
    k_x : float
        Tread longitudinal stiffness per unit contact length per unit deflection of the new tyre
        [N/m^2]. 9.0e6, so that the brush slip stiffness C = 2 k_x a^2 is about 20 F_z at the
        paper's 3800 N. With ``tread_stiffness="series"`` it rises as the tread wears (``G_t``).
    mu_s, mu_d : float
        Static / sliding friction coefficients [-]. 1.0 / 0.8, dry asphalt.
    unitire_n, unitire_lambda, unitire_skew : float
        Unitire pressure factors (Eqs. 21-22; Guo & Lu 2007): uniformity n [-] (2.0, a
        flat-topped passenger-tyre footprint), concave-convex lambda [-] (0.0) and skew
        Delta/a [-] (0.05, centre of pressure shifted forward, towards the leading edge, by
        about a rolling-resistance coefficient 0.01 times R0 at a ~ 65 mm). With
        ``footprint="load_dependent"`` n and lambda follow the operating point and these two
        fields change meaning: ``unitire_n`` is the flattest uniformity the footprint reaches
        before it turns concave (>= 1) and ``unitire_lambda`` an offset added to the law's
        lambda (the tyre-to-tyre spread around the law); see :mod:`physics.footprint`.
    E_tread : float
        Effective compression modulus of the tread layer over the gross contact area [Pa]. 5.0e6
        (a grooved passenger tread). The layer's radial stiffness per unit length is
        E_tread b_t / l with the conforming contact (docs/physics.md, Sec. 5.4) and E_tread b / l
        in the prescribed contact's deflection (Sec. 5.3); a worn, thinner tread compresses less.
    G_t : float
        Effective shear modulus of the tread blocks over the gross contact area [Pa]. 1.25e6
        (docs/physics.md, Sec. 6.6): with it the new tread's blocks carry half of the
        longitudinal compliance 1 / k_x, the carcass and belt the other half.
    b_t : float
        Contact (tread) width [m]. 0.155, about three quarters of the 205 mm section width
        (docs/physics.md, Sec. 9). Used by the tread layer's radial and shear stiffness.
    q_ra1, q_ra2 : float
        Contact-length coefficients of a = R0 (q_ra2 rho/R0 + q_ra1 sqrt(rho/R0)) [-]: 0.9,
        0.4 (de Hoogh's a = 0.4 R0 (rho/R0 + 2.25 sqrt(rho/R0)), MF-Swift form).
    I_r : float
        Rim + hub moment of inertia about the axle [kg m^2]. 0.6 (16-inch steel wheel); used
        only by the zeroth-order rotation frequency, Eq. 60.
    n_modes : int
        Number of ring modes in the modal sum (Sec. 4.1 uses 60).

    Model variants (issues 9 and 17; docs/physics.md):

    contact : str
        ``"conforming"`` (default): the line pressure and the contact length come out of a
        contact solve, the deformed tread surface lying on the road wherever it carries
        pressure (docs/physics.md, Sec. 5.4); ``"prescribed"``: the Unitire pressure over the de
        Hoogh contact length (``footprint`` chooses its shape factors).
    tread_stiffness : str
        ``"series"`` (default): k_x(l) = 1 / (l / (G_t b_t) + 1 / k_c), the tread blocks in series
        with the carcass, k_c fixed by k_x at the new depth; ``"constant"``: k_x at every depth.
    footprint : str
        ``"load_dependent"`` (default): the Unitire n and lambda follow the load, pressure and
        contact length through the membrane law of :func:`physics.footprint.footprint_shape`;
        ``"constant"``: the paper's fixed shape factors ``unitire_n``, ``unitire_lambda``. Only
        used with ``contact="prescribed"``.
    tread_shear : str
        ``"kinematic"`` (default): the bristles are sheared by the belt's own kinematics (tip
        speed from the ring's curvature) plus the slip, solved together with the ring;
        ``"slip_only"``: the paper's brush, sheared by the imposed slip alone (Eq. 23).
    footprint_centre_ratio : float
        Centre line load of the load-dependent footprint over the inflation line load p0 b
        [-]. 0.82 = b_t / b: in the flattened centre of a radial tyre's footprint the contact
        pressure is the inflation pressure (Clark, ed., Mechanics of Pneumatic Tires, NBS
        Monograph 122, 1971, Sec. 5, Eq. 5.9), carried over the contact width b_t, not the ring
        width b. Only used with ``contact="prescribed", footprint="load_dependent"``.

    ``contact="prescribed", footprint="constant", tread_shear="slip_only",
    tread_stiffness="constant"`` is the paper's model (:data:`PAPER_EXACT`).
    """

    R: float = 0.3023
    h: float = 0.006
    b: float = 0.189
    l: float = 0.01076
    y: float = 0.00315
    E: float = 6.0e8
    rho: float = 2030.0
    k_w: float = 9.5e5
    k_v: float = 2.1e5
    zeta: float = 0.04
    k_x: float = 9.0e6
    mu_s: float = 1.0
    mu_d: float = 0.8
    unitire_n: float = 2.0
    unitire_lambda: float = 0.0
    unitire_skew: float = 0.05
    E_tread: float = 5.0e6
    q_ra1: float = 0.9
    q_ra2: float = 0.4
    I_r: float = 0.6
    n_modes: int = 60
    footprint: str = "load_dependent"
    tread_shear: str = "kinematic"
    footprint_centre_ratio: float = 0.82
    contact: str = "conforming"
    tread_stiffness: str = "series"
    G_t: float = 1.25e6
    b_t: float = 0.155

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in _CHOICES:
                if value not in _CHOICES[f.name]:
                    raise ValueError(f"TireParameters.{f.name} must be one of {_CHOICES[f.name]}, got {value!r}")
                continue
            if f.name == "n_modes":
                if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not 2 <= value <= 2000:
                    raise ValueError(
                        f"TireParameters.n_modes must be an integer in [2, 2000], got {value!r}"
                    )
                object.__setattr__(self, f.name, int(value))  # numpy integers too, stored as int
                continue
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
                raise ValueError(f"TireParameters.{f.name} must be a finite number, got {value!r}")
            object.__setattr__(self, f.name, float(value))  # numpy scalars too, stored as float
        check_parameter_values({f.name: getattr(self, f.name) for f in fields(self)}, "TireParameters.")

    @property
    def tread_surface_offset(self) -> float:
        """Distance from the neutral line to the new tread surface h/2 + l [m]."""
        return 0.5 * self.h + self.l

    @property
    def A(self) -> float:
        """Ring cross-section area b*h [m^2]."""
        return self.b * self.h

    @property
    def I(self) -> float:  # noqa: E743 - the textbook symbol
        """Second moment of the ring section b*h^3/12 [m^4]."""
        return self.b * self.h**3 / 12.0

    @property
    def outer_radius_new(self) -> float:
        """Unloaded outer radius of the new tyre R + h/2 + l [m]."""
        return self.R + 0.5 * self.h + self.l

    def replace(self, **changes) -> TireParameters:
        """Return a copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


# Valid ranges, checked on construction and on per-trace arrays alike: (low, high, low_open).
_POSITIVE = (0.0, math.inf, True)
_RANGES: dict[str, tuple[float, float, bool]] = {
    "R": _POSITIVE, "h": _POSITIVE, "b": _POSITIVE, "l": _POSITIVE, "y": _POSITIVE,
    "E": _POSITIVE, "rho": _POSITIVE, "k_w": _POSITIVE, "k_v": _POSITIVE,
    "zeta": (0.0, 1.0, False), "k_x": _POSITIVE, "mu_s": _POSITIVE, "mu_d": _POSITIVE,
    "unitire_n": (0.5, 20.0, False), "unitire_lambda": (-1.0, 10.0, True),
    "unitire_skew": (-0.3, 0.3, False), "E_tread": _POSITIVE,
    "q_ra1": _POSITIVE, "q_ra2": (0.0, math.inf, False), "I_r": _POSITIVE,
    "footprint_centre_ratio": (0.5, 2.0, False), "G_t": _POSITIVE, "b_t": _POSITIVE,
}
_CHOICES = {"footprint": FOOTPRINT_MODELS, "tread_shear": TREAD_SHEAR_MODELS, "contact": CONTACT_MODELS,
            "tread_stiffness": TREAD_STIFFNESS_MODELS}

#: Fields that ``simulate_batch`` accepts as per-trace keyword arrays.
PER_TRACE_FIELDS = tuple(_RANGES)


def real_array(name: str, value):
    """``value`` as a float ndarray; a ValueError naming ``name`` for a boolean, a string, a complex or
    any other non-real value (never converted or cut to its real part) and for NaN or inf."""
    import numpy as np

    kind = np.asarray(value).dtype.kind
    if kind == "b":
        raise ValueError(f"{name} must be a number, got a boolean")
    if kind not in "iuf":
        raise ValueError(f"{name} must be a real number or a 1-D array of them, got {value!r:.60}")
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def check_parameter_values(values: dict, prefix: str = "") -> None:
    """Raise ``ValueError`` naming the first parameter outside its valid range.

    ``values`` maps field names to scalars or numpy arrays (per-trace values).
    """
    import numpy as np

    for name, (lo, hi, lo_open) in _RANGES.items():
        if name not in values:
            continue
        v = np.asarray(values[name], dtype=float)
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{prefix}{name} must be finite")
        bad_lo = np.any(v <= lo) if lo_open else np.any(v < lo)
        if bad_lo or np.any(v > hi):
            got = f"{float(v):g}" if v.ndim == 0 else f"{v.min():g}..{v.max():g}"
            bracket = "(" if lo_open else "["
            raise ValueError(f"{prefix}{name} must lie in {bracket}{lo:g}, {hi:g}], got {got}")
    if "y" in values and "h" in values:
        if np.any(np.asarray(values["y"]) > 0.5 * np.asarray(values["h"]) + 0.02):
            raise ValueError(f"{prefix}y (neutral line to liner) must be below h/2 + 20 mm")
    if "mu_s" in values and "mu_d" in values:
        if np.any(np.asarray(values["mu_d"]) > np.asarray(values["mu_s"])):
            raise ValueError(f"{prefix}mu_d (sliding friction) must not exceed mu_s (static)")
    if values.get("tread_stiffness") == "series" and {"k_x", "l", "G_t", "b_t"} <= set(values):
        block = np.asarray(values["G_t"]) * np.asarray(values["b_t"]) / np.asarray(values["l"])
        if np.any(np.asarray(values["k_x"]) >= block):
            raise ValueError(
                f"{prefix}k_x must be below G_t b_t / l (the new tread blocks' own shear stiffness, "
                f"{float(np.min(block)):.3g} N/m^2) with tread_stiffness='series': the carcass would "
                "need a negative compliance"
            )
    if "b_t" in values and "b" in values and np.any(np.asarray(values["b_t"]) > 1.5 * np.asarray(values["b"])):
        raise ValueError(f"{prefix}b_t (contact width) must not exceed 1.5 b (the ring width)")
    load_dependent = values.get("footprint", "constant") == "load_dependent"
    if load_dependent and "unitire_n" in values and np.any(np.asarray(values["unitire_n"]) < 1.0):
        v = np.asarray(values["unitire_n"], dtype=float)
        raise ValueError(
            f"{prefix}unitire_n must lie in [1, 20] with footprint='load_dependent' (the flattest "
            f"uniformity the footprint law reaches), got {v.min():g}"
        )
    if {"unitire_n", "unitire_lambda", "unitire_skew"} <= set(values):
        from .contact import unitire_coefficients

        # The load-dependent law spans n in [1, unitire_n] and lambda >= unitire_lambda; |B|
        # falls with n and with lambda, so n = 1, lambda = unitire_lambda is the worst case.
        n_worst = 1.0 if load_dependent else values["unitire_n"]
        _, B = unitire_coefficients(n_worst, values["unitire_lambda"], values["unitire_skew"])
        if np.any(np.abs(B) > 1):
            raise ValueError(
                f"{prefix}unitire_skew too large for unitire_n / unitire_lambda: the pressure "
                "would turn negative at a contact edge (need |B| <= 1 in Eq. 22"
                + (", for every n in [1, unitire_n] of the load-dependent footprint)" if load_dependent else ")")
            )
    if "h" in values and "R" in values:
        if np.any(np.asarray(values["h"]) >= 0.2 * np.asarray(values["R"])):
            raise ValueError(f"{prefix}h must be below R/5 (thin-ring theory)")


#: The paper's 205/55R16 tyre (Table 1 plus the documented defaults above).
PAPER_205_55R16 = TireParameters()

#: The same tyre in the paper's own model: prescribed contact with fixed Unitire factors, slip-only
#: brush, a tread stiffness that does not follow the depth.
PAPER_EXACT = TireParameters(contact="prescribed", footprint="constant", tread_shear="slip_only",
                             tread_stiffness="constant")

#: Configuration keys (units in the name, ``conf/tire/*.yaml``) -> :class:`TireParameters` fields.
CONFIG_KEYS = {
    "R_m": "R", "h_m": "h", "b_m": "b", "l_m": "l", "y_m": "y", "E_Pa": "E",
    "rho_kg_m3": "rho", "k_w_N_m2": "k_w", "k_v_N_m2": "k_v", "zeta": "zeta",
    "k_x_N_m2": "k_x", "mu_s": "mu_s", "mu_d": "mu_d", "unitire_n": "unitire_n",
    "unitire_lambda": "unitire_lambda", "unitire_skew": "unitire_skew",
    "E_tread_Pa": "E_tread", "q_ra1": "q_ra1", "q_ra2": "q_ra2", "I_r_kg_m2": "I_r",
    "n_modes": "n_modes", "footprint": "footprint", "tread_shear": "tread_shear",
    "footprint_centre_ratio": "footprint_centre_ratio", "contact": "contact",
    "tread_stiffness": "tread_stiffness", "G_t_Pa": "G_t", "b_t_m": "b_t",
}


def tire_from_config(section, where: str = "tire") -> TireParameters:
    """:class:`TireParameters` from a ``conf/tire`` mapping (keys of :data:`CONFIG_KEYS`).

    ``name`` is an optional label; a missing key keeps the default. Raises ``ValueError``
    naming the configuration key (``tire.zeta must lie in ...``) for an unknown key or a bad value.
    """
    if not isinstance(section, Mapping):
        raise ValueError(f"{where} must be a mapping of the keys {sorted(CONFIG_KEYS)}, got {section!r}")
    unknown = sorted(set(section) - set(CONFIG_KEYS) - {"name"})
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; valid: {sorted(CONFIG_KEYS)}")
    try:
        return TireParameters(**{CONFIG_KEYS[k]: v for k, v in section.items() if k != "name"})
    except (TypeError, ValueError) as err:
        msg = str(err)
        for key, field in CONFIG_KEYS.items():
            msg = msg.replace(f"TireParameters.{field} ", f"{where}.{key} ")
        raise ValueError(msg) from None
