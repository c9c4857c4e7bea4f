"""Strain traces at the inner liner for operating points: footprint, tread shear, ring response.

``simulate_batch`` is the vectorised entry point used for datasets; ``simulate`` is the same
code for one operating point. Pipeline per trace (all traces at once, no Python loop;
docs/physics.md, Sec. 2):

1. bristle length l = l_new - wear, unloaded outer radius R0 = R + h/2 + l;
2. contact half-length a, prescribed or from the deflection fixed point
   a = R0 (q_ra2 rho/R0 + q_ra1 sqrt(rho/R0)) (docs/physics.md, Sec. 5.3), with the vertical
   deflection rho = ring centre deflection (undamped, vertical load) + tread compression;
3. Unitire pressure (Eqs. 20-22) with fixed or load-dependent shape factors
   (:mod:`physics.footprint`), on a uniform angle grid;
4. longitudinal stress: the paper's slip-only brush (Eq. 23) with Omega = V / R0, or the
   kinematic brush solved together with the ring (:mod:`physics.coupled`), which also gives
   the free-rolling radius R_e and Omega = V (1 + kappa) / R_e;
5. projection on the ring (Eq. 57), modal solution (Eqs. 50-54), liner strain (Eqs. 58-59).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from .block import WINDOW_GROWTH, contact_window, solve_block
from .contact import unitire_shape
from .footprint import A_MAX_OVER_R0, MIN_CONTACT_STEPS, solve_contact_half_length
from .parameters import PER_TRACE_FIELDS, TireParameters, check_parameter_values, real_array
from .ring import _fourier_basis
from .threads import blas_on_one_thread, block_threads, solve_side_by_side

__all__ = ["OperatingCondition", "SimulationResult", "simulate_batch", "simulate_batch_at_force", "simulate"]

_BLOCK = 1024  # traces per internal block
_RESULT_FIELDS = ("contact_half_length_m", "deflection_m", "Fx_N", "sliding_fraction", "omega_rad_s",
                  "rolling_radius_m", "static_friction_used", "slip_ratio")


@dataclass(frozen=True)
class OperatingCondition:
    """One operating point.

    Attributes
    ----------
    load_N : float
        Vertical wheel load F_z [N], > 0.
    pressure_Pa : float
        Inflation pressure [Pa], > 0.
    speed_mps : float
        Forward speed [m/s], >= 0.
    slip_ratio : float
        Longitudinal slip ratio kappa = (Omega R_e - V)/V [-], |kappa| < 1; > 0 driving,
        < 0 braking (SAE / ISO 8855). R_e is the free-rolling radius (F_x = 0 at kappa = 0)
        with the kinematic tread shear, R0 with the paper's slip-only brush.
    wear_m : float
        Tread wear [m], 0 <= wear < l.
    """

    load_N: float
    pressure_Pa: float
    speed_mps: float
    slip_ratio: float = 0.0
    wear_m: float = 0.0


@dataclass(frozen=True)
class SimulationResult:
    """Liner strain traces and per-trace diagnostics.

    Attributes
    ----------
    phi : ndarray (n_angles,)
        One revolution of fixed-frame angles from -pi, contact centre at 0 [rad]; a sensor
        sweeps it forward in time, the leading edge (phi < 0) first.
    strain : ndarray (n, n_angles) or (n_angles,)
        Circumferential strain at the inner liner [-] (z = -y).
    contact_half_length_m, deflection_m, Fx_N : ndarray (n,) or float
        Contact half-length a [m], vertical deflection at the contact centre (ring + tread
        compression) [m], longitudinal road force on the tyre [N] (+ forward).
    sliding_fraction : ndarray (n,) or float
        Share of the contact length where the tread slides [-].
    omega_rad_s : ndarray (n,) or float
        Wheel angular speed used [rad/s].
    rolling_radius_m : ndarray (n,) or float
        Effective rolling radius R_e [m]: V / Omega at free rolling (F_x = 0 at slip ratio 0);
        the slip ratio is measured against it. The slip-only brush has no free-rolling shear,
        so there it is the unloaded outer radius R0 that sets Omega = V / R0.
    static_friction_used : ndarray (n,) or float
        Static friction coefficient of the stick/slip solve [-]: mu_s, except for the rare
        operating points whose steady stick/slip state is bistable, where it is lowered towards
        mu_d until the ring-brush fixed point exists (docs/physics.md, Sec. 6.4).
    slip_ratio : ndarray (n,) or float
        Slip ratio kappa of the trace [-]: the input of :func:`simulate_batch`, the solved one of
        :func:`simulate_batch_at_force`.
    """

    phi: np.ndarray
    strain: np.ndarray
    contact_half_length_m: np.ndarray
    deflection_m: np.ndarray
    Fx_N: np.ndarray
    sliding_fraction: np.ndarray
    omega_rad_s: np.ndarray
    rolling_radius_m: np.ndarray
    static_friction_used: np.ndarray
    slip_ratio: np.ndarray


def _prepare(params, load_N, pressure_Pa, speed_mps, slip_ratio, wear_m, n_angles, overrides, Fx_N=None):
    """Validate every input and return (B,1) columns (``Fx_target_N`` from ``Fx_N`` if given); no
    work before this succeeds."""
    if not isinstance(params, TireParameters):
        raise ValueError("params must be a TireParameters instance")
    unknown = set(overrides) - set(PER_TRACE_FIELDS) - {"contact_half_length_m"}
    if unknown:
        raise ValueError(
            f"unknown per-trace keyword(s) {sorted(unknown)}; valid: "
            f"{sorted(PER_TRACE_FIELDS) + ['contact_half_length_m']}"
        )
    if isinstance(n_angles, bool) or not isinstance(n_angles, (int, np.integer)):
        raise ValueError(f"n_angles must be an integer, got {n_angles!r}")
    if n_angles < 2 * params.n_modes + 2:
        raise ValueError(
            f"n_angles must be >= 2 * n_modes + 2 = {2 * params.n_modes + 2} to resolve every mode"
        )
    named = {
        "load_N": load_N, "pressure_Pa": pressure_Pa, "speed_mps": speed_mps,
        "slip_ratio": slip_ratio, "wear_m": wear_m, **overrides,
    }
    if Fx_N is not None:
        named["Fx_N"] = Fx_N
    arrays = {}
    for name, value in named.items():
        arrays[name] = real_array(name, value)
    try:
        bshape = np.broadcast_shapes(*(a.shape for a in arrays.values()))
    except ValueError:
        shapes = {k: a.shape for k, a in arrays.items()}
        raise ValueError(f"inputs do not broadcast together: {shapes}") from None
    if len(bshape) > 1:
        raise ValueError(f"inputs must be scalars or 1-D per-trace arrays, broadcast shape {bshape}")
    B = bshape[0] if bshape else 1
    if B == 0:
        empty = [k for k, a in arrays.items() if a.size == 0]
        raise ValueError(f"inputs must hold at least one trace, got empty arrays: {empty}")
    cols = {k: np.broadcast_to(a, (B,)).astype(float)[:, None] for k, a in arrays.items()}

    def need(name, ok, rng):
        if not np.all(ok):
            v = cols[name]
            raise ValueError(f"{name} must lie in {rng}, got {v.min():g}..{v.max():g}")

    need("load_N", cols["load_N"] > 0, "(0, inf) N")
    need("pressure_Pa", cols["pressure_Pa"] > 0, "(0, inf) Pa")
    need("speed_mps", cols["speed_mps"] >= 0, "[0, inf) m/s")
    need("slip_ratio", np.abs(cols["slip_ratio"]) < 1, "(-1, 1)")
    p = {f.name: getattr(params, f.name) for f in fields(params) if f.name != "n_modes"}
    p.update({k: cols[k] for k in overrides if k in PER_TRACE_FIELDS})
    if np.ndim(p["R"]) == 2 and np.all(p["R"] == p["R"][0, 0]):  # one ring: one contact grid
        p["R"] = float(p["R"][0, 0])
    check_parameter_values(p)
    # Eq. 47's k_1 = k_v + k_w - 2 rho A Omega^2 must stay positive: Omega = V (1 + kappa) / R_e
    # below sqrt((k_v + k_w) / (2 rho A)), bounded here with R_e >= R.
    omega_max = np.sqrt((p["k_v"] + p["k_w"]) / (2 * p["rho"] * p["b"] * p["h"]))
    v_max = omega_max * p["R"] / (1 + np.abs(cols["slip_ratio"]))
    need("speed_mps", cols["speed_mps"] < v_max, f"[0, {np.min(v_max):.4g}) m/s (the ring's critical speed "
         "sqrt((k_v + k_w) / (2 rho b h)) R / (1 + |slip_ratio|))")
    l_new = np.broadcast_to(np.asarray(p["l"], dtype=float), (B, 1))
    need("wear_m", (cols["wear_m"] >= 0) & (cols["wear_m"] < l_new), "[0, l) with l the new tread thickness")
    if Fx_N is not None:  # below full sliding, F_x(kappa) has a root on its rising branch
        need("Fx_N", np.abs(cols["Fx_N"]) < p["mu_d"] * cols["load_N"], "(-mu_d load_N, mu_d load_N) N")
        cols["Fx_target_N"] = cols.pop("Fx_N")
    if "contact_half_length_m" in cols:
        if p["contact"] == "conforming":
            raise ValueError("contact_half_length_m prescribes the contact of contact='prescribed'; the "
                             "conforming contact solves its own length")
        R0 = p["R"] + 0.5 * p["h"] + l_new - cols["wear_m"]
        need("contact_half_length_m",
             (cols["contact_half_length_m"] > 0) & (cols["contact_half_length_m"] < A_MAX_OVER_R0 * R0),
             f"(0, {A_MAX_OVER_R0} * outer radius)")
    if p["footprint"] == "constant":
        # Every Unitire shape must stay non-negative (|B| <= 1); raises naming unitire_skew.
        unitire_shape(np.zeros(1), p["unitire_n"], p["unitire_lambda"], p["unitire_skew"])
    return B, cols, p


def simulate_batch(params: TireParameters, load_N, pressure_Pa, speed_mps, slip_ratio, wear_m,
                   n_angles: int = 1024, load_grid: int = 2048,
                   threads: int | None = None, **per_trace) -> SimulationResult:
    """Liner strain traces for many operating points at once.

    Parameters
    ----------
    params : TireParameters
        The tyre (``docs/physics.md`` for every default).
    load_N : array_like
        Vertical load F_z [N], > 0.
    pressure_Pa : array_like
        Inflation pressure [Pa], > 0.
    speed_mps : array_like
        Forward speed [m/s], >= 0 and below the ring's critical speed sqrt((k_v + k_w) /
        (2 rho b h)) R / (1 + |slip_ratio|) (151.7 m/s free rolling, default tyre).
    slip_ratio : array_like
        Slip ratio kappa = (Omega R_e - V) / V [-], |kappa| < 1, > 0 driving, < 0 braking;
        with the kinematic tread shear R_e is the free-rolling radius, so 0 is free rolling.
    wear_m : array_like
        Tread wear [m], 0 <= wear < params.l. Converges down to about 0.8 mm of tread left; below
        about 0.3 mm (a bald tread) most traces raise RuntimeError, as can an overloaded,
        under-inflated tyre (7.5-12 kN at 105-160 kPa) with 1-2 mm left (docs/physics.md, Sec. 6.4).
    n_angles : int
        Points per revolution of the output trace (>= 2 n_modes + 2).
    load_grid : int
        Points per revolution of the grid on which the contact loads are integrated.
    threads : int or None
        Threads solving the call's blocks (up to 1024 traces) side by side (>= 1; the result does not depend
        on it). None: as many as BLAS may use (1 under ``threadpool_limits(1)``, OMP_NUM_THREADS=1).
    **per_trace : array_like
        Per-trace values of any scalar field of :class:`TireParameters` (``mu_s``, ``mu_d``,
        ``k_x``, ``zeta``, ``k_w``, ``k_v``, ``E``, ``unitire_n``, ``unitire_lambda``,
        ``unitire_skew``, ``footprint_centre_ratio``, ...) and ``contact_half_length_m`` [m] to
        prescribe a instead of solving for it. Everything broadcasts together to n traces.
        The model variant (``params.footprint``, ``params.tread_shear``) is one per call.

    Returns
    -------
    SimulationResult
        ``strain`` (n, n_angles) and per-trace diagnostics, among them ``rolling_radius_m``.

    Raises
    ------
    ValueError
        Naming the first invalid input, before any computation.
    RuntimeError
        A trace whose ring-brush fixed point does not converge even without static friction.

    Examples
    --------
    >>> import physics
    >>> r = physics.simulate_batch(physics.TireParameters(), 3800.0, 2.1e5, 40 / 3.6, [0.0, 0.02], 0.0)
    >>> [round(float(f)) for f in r.Fx_N]      # free rolling (zero torque: rolling resistance), driving [N]
    [-5, 701]
    >>> round(float(r.rolling_radius_m[0]) * 1e3, 1)      # R_e between R and R0 [mm]
    307.8
    """
    B, c, p = _prepare(params, load_N, pressure_Pa, speed_mps, slip_ratio, wear_m, n_angles, per_trace)
    _check_load_grid(load_grid, c, p)
    return _simulate_columns(params.n_modes, B, c, p, n_angles, load_grid, threads)


def simulate_batch_at_force(params: TireParameters, load_N, pressure_Pa, speed_mps, Fx_N, wear_m,
                            n_angles: int = 1024, load_grid: int = 2048,
                            threads: int | None = None, **per_trace) -> SimulationResult:
    """Liner strain traces at demanded longitudinal forces: the slip ratio is solved for.

    The same model as :func:`simulate_batch` (arguments alike, ``Fx_N`` in place of
    ``slip_ratio``), for the kinematic tread shear (``params.tread_shear="kinematic"``): after
    free rolling (which fixes R_e), Newton steps of mu = (1 + kappa) / R_e towards the demanded
    F_x = sum tau dx run inside the ring-brush fixed point, then the solve at the slip ratio found
    polishes the trace. So the trace is :func:`simulate_batch`'s at ``result.slip_ratio`` (to the
    fixed point's tolerance), and ``result.Fx_N`` is the demand to a small fraction of a newton;
    but where the stick/slip state is bistable (docs/physics.md, Sec. 6.4; about one trace in
    6,000 of demands below 0.8 mu_d F_z) the two solves may settle in different states, with
    another ``static_friction_used``, both converged.

    A demand must lie on the rising branch of F_x(kappa): between the forces of full sliding,
    +-mu_d F_z, is safe; beyond the peak of the curve there is no solution, and on its falling
    branch the root found is not the rising one. Check ``result.Fx_N`` against the demand.

    Raises
    ------
    ValueError
        Naming the first invalid input (``Fx_N`` must be finite), before any computation.
    """
    if params.tread_shear != "kinematic":
        raise ValueError("simulate_batch_at_force needs params.tread_shear='kinematic' (with the slip-only brush "
                         "F_x(kappa) is explicit: invert it, or use simulate_batch)")
    B, c, p = _prepare(params, load_N, pressure_Pa, speed_mps, 0.0, wear_m, n_angles, per_trace, Fx_N=Fx_N)
    _check_load_grid(load_grid, c, p)
    return _simulate_columns(params.n_modes, B, c, p, n_angles, load_grid, threads)


def _check_load_grid(load_grid, c, p):
    if isinstance(load_grid, bool) or not isinstance(load_grid, (int, np.integer)) or load_grid < 256:
        raise ValueError(f"load_grid must be an integer >= 256, got {load_grid!r}")
    if "contact_half_length_m" in c:
        a_min = MIN_CONTACT_STEPS * 2 * np.pi / load_grid * p["R"]
        if np.any(c["contact_half_length_m"] < a_min):
            raise ValueError(f"contact_half_length_m must be >= {MIN_CONTACT_STEPS} load-grid steps, "
                             f"{np.min(a_min):.4g} m at load_grid={load_grid} (raise load_grid for a shorter "
                             f"contact), got {np.min(c['contact_half_length_m']):g}")


def _simulate_columns(nm, B, c, p, n_angles, load_grid, threads=None):
    """simulate_batch on validated columns: blocks of traces on ``threads`` threads, then the strain."""
    threads = block_threads(threads)  # (checked before any work)
    # Work in blocks: a block's per-trace arrays stay in cache (beats one huge pass); physics.threads runs them.
    out = {k: np.empty(B) for k in _RESULT_FIELDS}
    spectra = np.empty((B, 2 * nm + 2))  # liner-strain Fourier coefficients, real then imaginary

    def rows(idx):
        return {k: v[idx] for k, v in c.items()}, {k: (v[idx] if np.ndim(v) == 2 else v) for k, v in p.items()}

    def _solve_rows(idx, window_scale):
        """Solve traces idx; a conforming contact that reached its grid's ends again on a wider grid."""
        cb, pb = rows(idx)
        if np.ndim(pb["R"]) == 2 and p["contact"] == "conforming":  # a block of one ring (see below)
            assert np.all(pb["R"] == pb["R"][0, 0])
            pb["R"] = float(pb["R"][0, 0])
        spectra[idx], diag, overflow = _simulate_block(pb, cb, nm, load_grid, window_scale)
        for k, v in diag.items():
            out[k][idx] = v
        if overflow.any():
            _solve_rows(idx[overflow], window_scale * WINDOW_GROWTH)

    blocks = [slice(s, min(s + _BLOCK, B)) for s in range(0, B, _BLOCK)]
    with blas_on_one_thread():
        rings = p["contact"] == "conforming" and np.ndim(p["R"]) == 2
        if p["tread_shear"] == "slip_only" and p["contact"] == "prescribed" or B <= _BLOCK and not rings:
            order = None
        elif p["contact"] == "conforming":
            order = np.argsort(contact_window(p, c, nm)[:, 0], kind="stable")  # similar grids per block
            if rings:  # the contact grid is one ring's: blocks of one ring radius each
                order = order[np.argsort(p["R"][order, 0], kind="stable")]
                cuts = np.flatnonzero(np.diff(p["R"][order, 0])) + 1
                starts = np.unique(np.concatenate([cuts, np.arange(0, B, _BLOCK)]))
                blocks = [slice(a, b) for a, b in zip(starts, [*starts[1:], B])]
        else:
            # The coupled solve works on the block's common contact grid: blocks of similar
            # contact length keep that grid short. Same numbers as unsorted, to rounding.
            if "contact_half_length_m" not in c:
                a = np.empty((B, 1))
                for sl in blocks:
                    cb, pb = rows(sl)
                    l_cur = pb["l"] - cb["wear_m"]
                    a[sl] = solve_contact_half_length(pb, cb["load_N"], cb["pressure_Pa"], l_cur,
                                                      pb["R"] + 0.5 * pb["h"] + l_cur, nm)
                c = {**c, "contact_half_length_m": a}
            order = np.argsort(c["contact_half_length_m"][:, 0], kind="stable")
        jobs = [np.arange(B)[sl if order is None else order[sl]] for sl in blocks]
        solve_side_by_side(lambda idx: _solve_rows(idx, 1.0), jobs, threads)
    # Strain at the output angles (Eq. 59): eps = Re sum S_n exp(i n phi), one real product. A
    # large product: here threaded BLAS pays (the caller's limit applies, e.g. 1 thread per worker).
    strain = np.empty((B, n_angles))
    cos_sin = _fourier_basis((-np.pi, 2 * np.pi / n_angles, n_angles), nm).T  # (2(N+1), K)
    for sl in blocks:
        np.matmul(spectra[sl], cos_sin, out=strain[sl])
    return SimulationResult(phi=-np.pi + 2 * np.pi * np.arange(n_angles) / n_angles, strain=strain, **out)


def _simulate_block(p, c, nm, load_grid, window_scale=1.0):
    """simulate_batch on validated (B, 1) columns: strain spectra (B, 2(N+1)), diagnostics, overflow."""
    sol = solve_block(p, c, nm, load_grid, window_scale)
    n = np.arange(nm + 1)
    dx = p["R"] * sol["key"][1]
    a = sol["a"][:, 0]
    # Liner strain (Eq. 59): eps = Re sum S_n exp(i n phi), S_n = (z / R^2) i (n - n^3) C_n, z = -y.
    S = (-p["y"] / p["R"] ** 2) * 1j * (n - n**3) * sol["C"]
    return np.concatenate([S.real, -S.imag], axis=1), {
        "contact_half_length_m": a, "deflection_m": sol["deflection"][:, 0],
        "Fx_N": np.sum(sol["tau"] * dx, axis=1),
        "sliding_fraction": np.sum(sol["sliding"] * dx, axis=1) / (2 * a),
        "omega_rad_s": sol["omega"][:, 0], "rolling_radius_m": sol["rolling_radius"][:, 0],
        "static_friction_used": sol["mu_s_used"][:, 0], "slip_ratio": sol["slip_ratio"][:, 0],
    }, sol["overflow"]


def simulate(params: TireParameters, condition: OperatingCondition | dict, **kwargs) -> SimulationResult:
    """One operating point, through :func:`simulate_batch`; arrays lose the trace axis.

    ``condition`` is an :class:`OperatingCondition` or a dict with its fields. Keyword
    arguments go to :func:`simulate_batch` (``n_angles``, per-trace parameter values, ...).
    """
    if isinstance(condition, dict):
        try:
            condition = OperatingCondition(**condition)
        except TypeError as err:
            raise ValueError(f"condition: {err}") from None
    if not isinstance(condition, OperatingCondition):
        raise ValueError("condition must be an OperatingCondition or a dict of its fields")
    values = (condition.load_N, condition.pressure_Pa, condition.speed_mps, condition.slip_ratio, condition.wear_m)
    if any(np.size(v) != 1 for v in (*values, *kwargs.values())):
        raise ValueError("simulate takes one operating point, scalars only: use simulate_batch for arrays")
    r = simulate_batch(params, *values, **kwargs)
    return SimulationResult(
        phi=r.phi,
        strain=r.strain[0],
        contact_half_length_m=float(r.contact_half_length_m[0]),
        deflection_m=float(r.deflection_m[0]),
        Fx_N=float(r.Fx_N[0]),
        sliding_fraction=float(r.sliding_fraction[0]),
        omega_rad_s=float(r.omega_rad_s[0]),
        rolling_radius_m=float(r.rolling_radius_m[0]),
        static_friction_used=float(r.static_friction_used[0]),
        slip_ratio=float(r.slip_ratio[0]),
    )
