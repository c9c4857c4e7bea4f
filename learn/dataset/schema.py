"""The schema of ``conf/generate.yaml``: Hydra structured configs with their range checks.

Hydra composes ``conf/generate.yaml`` on top of :class:`GenerateConfig` (registered as
``generate_schema``), so an unknown key or a value of the wrong type fails at composition with
its full key. :func:`load` then builds the dataclasses, whose ``__post_init__`` checks every
range and names the key (:class:`learn.config.ConfigError`), before any work.

The tyre has one vocabulary: config keys carry their SI unit (``R_m``, ``E_Pa``); the one
table from them to :class:`physics.TireParameters` fields is ``physics.CONFIG_KEYS``
(:data:`TIRE_KEYS`), which :class:`TireConfig`'s fields follow.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from physics import CONFIG_KEYS, TireParameters, tire_from_config

from ..config import ConfigError, check_keys, integer, number
from .drives import DrivePlan, TyrePlan
from .fleet import Fleet
from .life import LifePlan
from .sampling import SamplingPlan
from .sensor import SensorModel
from .stream_sensor import StreamModel

__all__ = ["TireConfig", "StorageConfig", "GenerateMlflowConfig", "GenerateConfig", "TIRE_KEYS", "load",
           "DriveStorageConfig", "SlipConfig", "GenerateDrivesConfig", "load_drives", "GenerateLifeConfig",
           "load_life"]


def _tire(name: str, doc: str):
    """A tyre config field [unit in its name] for ``TireParameters.<name>``; None: its default."""
    return field(default=None, metadata={"field": name, "doc": doc})


@dataclass
class TireConfig:
    """``tire``: the tyre, SI units in the key names; an unset key keeps the physics default."""

    name: str | None = None
    R_m: float | None = _tire("R", "ring neutral-line radius [m]")
    h_m: float | None = _tire("h", "ring (belt) thickness [m]")
    b_m: float | None = _tire("b", "ring width [m]")
    l_m: float | None = _tire("l", "new tread thickness [m]")
    y_m: float | None = _tire("y", "neutral line to inner liner [m]")
    E_Pa: float | None = _tire("E", "homogenised ring modulus [Pa]")
    rho_kg_m3: float | None = _tire("rho", "ring density [kg/m^3]")
    k_w_N_m2: float | None = _tire("k_w", "radial foundation stiffness [N/m^2]")
    k_v_N_m2: float | None = _tire("k_v", "tangential foundation stiffness [N/m^2]")
    zeta: float | None = _tire("zeta", "modal damping ratio [-]")
    k_x_N_m2: float | None = _tire("k_x", "tread longitudinal stiffness of the new tread [N/m^2]")
    mu_s: float | None = _tire("mu_s", "static friction [-]")
    mu_d: float | None = _tire("mu_d", "sliding friction [-]")
    unitire_n: float | None = _tire("unitire_n", "Unitire uniformity factor [-]")
    unitire_lambda: float | None = _tire("unitire_lambda", "Unitire concave-convex factor [-]")
    unitire_skew: float | None = _tire("unitire_skew", "Unitire skew Delta/a [-]")
    E_tread_Pa: float | None = _tire("E_tread", "tread compression modulus [Pa]")
    G_t_Pa: float | None = _tire("G_t", "tread block shear modulus [Pa]")
    b_t_m: float | None = _tire("b_t", "contact (tread) width [m]")
    q_ra1: float | None = _tire("q_ra1", "contact-length coefficient [-]")
    q_ra2: float | None = _tire("q_ra2", "contact-length coefficient [-]")
    I_r_kg_m2: float | None = _tire("I_r", "rim + hub inertia [kg m^2]")
    n_modes: int | None = _tire("n_modes", "ring modes in the modal sum [-]")
    footprint: str | None = _tire("footprint", "Unitire shape: 'load_dependent' law or 'constant' (paper)")
    tread_shear: str | None = _tire("tread_shear", "bristle shear: 'kinematic' or 'slip_only' (paper)")
    footprint_centre_ratio: float | None = _tire("footprint_centre_ratio",
                                                 "centre line load / inflation line load p0 b [-]")
    contact: str | None = _tire("contact", "contact: 'conforming' (solved) or 'prescribed' (Unitire, paper)")
    tread_stiffness: str | None = _tire("tread_stiffness",
                                        "k_x against the tread depth: 'series' or 'constant' (paper)")

    def parameters(self, where: str = "tire") -> TireParameters:
        """The :class:`physics.TireParameters`; its range errors name the config key."""
        try:
            return tire_from_config(self.values(), where)
        except ValueError as err:
            raise ConfigError(str(err)) from None

    def values(self) -> dict:
        """The keys that are set (``name`` excluded), in config units."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if f.name != "name" and getattr(self, f.name) is not None}


#: Tyre config key (unit in the name) -> :class:`physics.TireParameters` field (SI): the physics
#: package's own table, which TireConfig's fields follow one to one.
TIRE_KEYS = dict(CONFIG_KEYS)


@dataclass
class _Grids:
    """The angle grids every layout stores (changing any of these changes the data)."""

    n_angles: int = MISSING     # points per revolution of the stored trace [-]
    load_grid: int = MISSING    # points per revolution of the contact-load grid [-]
    store_clean: bool = False   # also store the pre-sensor strain

    def check(self, n_modes: int) -> None:
        integer(self.n_angles, "storage.n_angles", 2 * n_modes + 2, 1 << 16)
        integer(self.load_grid, "storage.load_grid", 256, 1 << 16)


@dataclass
class StorageConfig(_Grids):
    """``storage``: the on-disk layout (changing any of these changes the data)."""

    shard_size: int = MISSING   # traces per shard [-]

    def check(self, n_modes: int) -> None:
        integer(self.shard_size, "storage.shard_size", 1, 1 << 20)
        super().check(n_modes)


@dataclass
class GenerateMlflowConfig:
    """``mlflow``: the generation run's tracking (``learn.tracking``)."""

    enabled: bool = True
    tracking_uri: str | None = None        # null: $MLFLOW_TRACKING_URI, else sqlite:///mlflow.db
    experiment: str = "dataset-generation"
    artifact_location: str | None = None   # artifact root of a new experiment


@dataclass
class GenerateConfig:
    """``conf/generate.yaml``. After construction: ``tire_parameters``, ``plan``, ``sensor_model``
    and ``n_shards`` hold the validated objects."""

    out_dir: str = MISSING                # dataset directory
    n_traces: int = MISSING               # traces in the dataset [-]
    layout: str = "traces"                # independent traces; `drives`: conf/generate_drives.yaml
    seed: int = MISSING                   # root of every random draw
    tire: TireConfig = field(default_factory=TireConfig)
    sampling: Any = MISSING               # checked by SamplingPlan.from_config
    sensor: Any = MISSING                 # checked by SensorModel.from_config
    storage: StorageConfig = field(default_factory=StorageConfig)
    workers: int | None = 0               # local processes; 0 or null: all cores
    shard: int | None = None              # make only this shard (cluster array job)
    verify: str | None = None             # check this dataset's checksums instead
    progress: bool = True
    mlflow: GenerateMlflowConfig = field(default_factory=GenerateMlflowConfig)

    def __post_init__(self):
        if not self.out_dir:
            raise ConfigError(f"out_dir must be a non-empty path, got {self.out_dir!r}")
        if self.layout != "traces":
            raise ConfigError(f"layout must be 'traces' in this config, got {self.layout!r}; drive "
                              "datasets: --config-name generate_drives")
        self.tire_parameters = self.tire.parameters()
        self.plan = SamplingPlan.from_config(self.sampling, self.tire_parameters)
        self.sensor_model = SensorModel.from_config(self.sensor)
        self.storage.check(self.tire_parameters.n_modes)
        integer(self.n_traces, "n_traces", 1, 1 << 30)
        integer(self.seed, "seed", 0, 2**63 - 1)
        integer(self.workers or 0, "workers", 0, 4096)
        self.n_shards = -(-self.n_traces // self.storage.shard_size)
        if self.shard is not None:
            integer(self.shard, "shard", 0, self.n_shards - 1)

    def data_config(self) -> dict:
        """The data-defining part (hashed into the plan): tyre, sampling, sensor, storage, size, seed."""
        tire = {k: v for k, v in dataclasses.asdict(self.tire).items() if v is not None}
        return {"tire": tire, "sampling": self.sampling, "sensor": _sensor(self.sensor, self.sensor_model),
                "storage": dataclasses.asdict(self.storage), "n_traces": self.n_traces, "seed": self.seed}


def _sensor(section, model) -> dict:
    """The ``sensor`` section with its ``trigger`` resolved (a section without it: the default)."""
    return {**dict(section), "trigger": model.trigger}


ConfigStore.instance().store(name="generate_schema", node=GenerateConfig)


def load(cfg) -> GenerateConfig:
    """A composed generation config (DictConfig or plain dict) -> checked :class:`GenerateConfig`."""
    if isinstance(cfg, GenerateConfig):
        return cfg
    if isinstance(cfg, DictConfig) and OmegaConf.get_type(cfg) is GenerateConfig:
        return OmegaConf.to_object(cfg)
    plain = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    known = {f.name for f in dataclasses.fields(GenerateConfig)}
    check_keys(plain, "config", {"out_dir", "n_traces", "seed", "tire", "sampling", "sensor", "storage"},
               known)
    check_keys(plain["tire"], "tire", set(), set(TIRE_KEYS) | {"name"})
    check_keys(plain["storage"], "storage", {"shard_size", "n_angles", "load_grid", "store_clean"})
    return _to_object(GenerateConfig, plain)


@dataclass
class DriveStorageConfig(_Grids):
    """``storage`` of the drive layout: whole drives per shard (changing any of these changes the data)."""

    drives_per_shard: int = MISSING  # drives per shard [-]

    def check(self, n_modes: int) -> None:
        integer(self.drives_per_shard, "storage.drives_per_shard", 1, 1 << 16)
        super().check(n_modes)


@dataclass
class SlipConfig:
    """``slip``: inversion of the tyre's F_x(kappa) for the demanded force (learn/dataset/slip.py)."""

    tolerance_N: float = 1.0   # largest accepted |F_x - demand| of a trace that is not saturated [N]
    max_iterations: int = 40   # simulations per trace at most [-]

    def check(self) -> None:
        number(self.tolerance_N, "slip.tolerance_N", 0, 1000, low_open=True)
        integer(self.max_iterations, "slip.max_iterations", 1, 200)


@dataclass
class GenerateDrivesConfig:
    """``conf/generate_drives.yaml``: tyres, vehicles and drives. After construction:
    ``tire_parameters``, ``tyre_plan``, ``drive_plan``, ``fleet_model``, ``sensor_model`` and
    ``n_shards`` hold the validated objects (``vehicle_model``: the fleet of one's car, else None)."""

    out_dir: str = MISSING            # dataset directory
    n_drives: int = MISSING           # drives in the dataset [-]
    seed: int = MISSING               # root of every random draw
    layout: str = "drives"
    tire: TireConfig = field(default_factory=TireConfig)
    sampling: Any = MISSING           # per-tyre draws: checked by TyrePlan.from_config
    tyres: Any = MISSING              # drives_per_tyre
    sensor: Any = MISSING             # checked by SensorModel.from_config
    vehicle: Any = MISSING            # checked by Vehicle.from_config (the fleet of one)
    fleet: Any = MISSING              # checked by Fleet.from_config (classes null: the vehicle alone)
    cycle: Any = MISSING              # checked by DrivePlan.from_config (with drive, road, pressure)
    drive: Any = MISSING
    road: Any = MISSING
    pressure: Any = MISSING
    slip: SlipConfig = field(default_factory=SlipConfig)
    storage: DriveStorageConfig = field(default_factory=DriveStorageConfig)
    stream: Any = None                # continuous gauge signals (learn/dataset/stream.py): true, or a mapping
    workers: int | None = 0
    shard: int | None = None
    verify: str | None = None
    progress: bool = True
    mlflow: GenerateMlflowConfig = field(default_factory=GenerateMlflowConfig)

    def __post_init__(self):
        if not self.out_dir:
            raise ConfigError(f"out_dir must be a non-empty path, got {self.out_dir!r}")
        if self.layout != "drives":
            raise ConfigError(f"layout must be 'drives' in this config, got {self.layout!r}")
        integer(self.n_drives, "n_drives", 1, 1 << 24)
        integer(self.seed, "seed", 0, 2**63 - 1)
        integer(self.workers or 0, "workers", 0, 4096)
        self.tire_parameters = self.tire.parameters()
        self.tyre_plan = TyrePlan.from_config(self.sampling, self.tyres, self.tire_parameters)
        self.fleet_model = Fleet.from_config(self.fleet, self.vehicle)
        self.vehicle_model = self.fleet_model.one
        self.drive_plan = DrivePlan.from_config(self.cycle, self.drive, self.road, self.pressure,
                                                self.fleet.get("styles"))
        self.sensor_model = SensorModel.from_config(self.sensor)
        self.storage.check(self.tire_parameters.n_modes)
        self.slip.check()
        self.stream_model = StreamModel.from_config(self.stream, self.sensor_model)  # None: off
        if self.stream_model is not None:
            self.stream_model.check(self.drive_plan, self.tire_parameters, self.tyre_plan.wear_levels_mm[-1])
        self.n_shards = -(-self.n_drives // self.storage.drives_per_shard)
        if self.shard is not None:
            integer(self.shard, "shard", 0, self.n_shards - 1)

    def data_config(self) -> dict:
        """The data-defining part (hashed into the plan)."""
        tire = {k: v for k, v in dataclasses.asdict(self.tire).items() if v is not None}
        keys = ("sampling", "tyres", "sensor", "vehicle", "fleet", "cycle", "drive", "road", "pressure")
        stream = {} if self.stream_model is None else {"stream": dataclasses.asdict(self.stream_model)}
        return {"layout": "drives", "tire": tire, **{k: getattr(self, k) for k in keys},
                "sensor": _sensor(self.sensor, self.sensor_model),
                "slip": dataclasses.asdict(self.slip), "storage": dataclasses.asdict(self.storage),
                "n_drives": self.n_drives, "seed": self.seed, **stream}  # no stream: the hash of before


ConfigStore.instance().store(name="generate_drives_schema", node=GenerateDrivesConfig)


def load_drives(cfg) -> GenerateDrivesConfig:
    """A composed drive-generation config (DictConfig or plain dict) -> checked :class:`GenerateDrivesConfig`."""
    if isinstance(cfg, GenerateDrivesConfig):
        return cfg
    plain = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    known = {f.name for f in dataclasses.fields(GenerateDrivesConfig)}
    check_keys(plain, "config", {"out_dir", "n_drives", "seed", "tire", "sampling", "tyres", "sensor",
                                 "vehicle", "fleet", "cycle", "drive", "road", "pressure", "storage"}, known)
    check_keys(plain["tire"], "tire", set(), set(TIRE_KEYS) | {"name"})
    check_keys(plain["storage"], "storage", {"drives_per_shard", "n_angles", "load_grid"}, {"store_clean"})
    if "slip" in plain:
        check_keys(plain["slip"], "slip", set(), {"tolerance_N", "max_iterations"})
    return _to_object(GenerateDrivesConfig, plain)


@dataclass
class GenerateLifeConfig:
    """``conf/generate_life.yaml``: tyres from installation to the wear limit (``learn/dataset/life.py``).

    The tyres, vehicle and drives are those of the drive layout (the same keys); ``life`` replaces
    ``n_drives`` and ``tyres``: each tyre's drives follow from its wear path. ``sampling.wear_levels_mm``
    is not used (a life's wear is continuous) and not part of the plan. After construction:
    ``tire_parameters``, ``tyre_plan``, ``drive_plan``, ``life_plan``, ``fleet_model`` (and
    ``vehicle_model``, its car for a fleet of one) and ``sensor_model`` hold the validated objects."""

    out_dir: str = MISSING
    n_tyres: int = MISSING            # tyres, each with its whole life [-]
    seed: int = MISSING
    layout: str = "life"
    tire: TireConfig = field(default_factory=TireConfig)
    sampling: Any = MISSING           # per-tyre nuisances: TyrePlan.from_config (wear levels unused)
    sensor: Any = MISSING
    vehicle: Any = MISSING            # the car of a fleet of one
    fleet: Any = MISSING              # checked by Fleet.from_config (classes null: the vehicle alone)
    cycle: Any = MISSING
    drive: Any = MISSING
    road: Any = MISSING
    pressure: Any = MISSING
    life: Any = MISSING               # checked by LifePlan.from_config
    slip: SlipConfig = field(default_factory=SlipConfig)
    storage: DriveStorageConfig = field(default_factory=DriveStorageConfig)
    workers: int | None = 0
    shard: int | None = None
    verify: str | None = None
    progress: bool = True
    mlflow: GenerateMlflowConfig = field(default_factory=GenerateMlflowConfig)

    def __post_init__(self):
        if not self.out_dir:
            raise ConfigError(f"out_dir must be a non-empty path, got {self.out_dir!r}")
        if self.layout != "life":
            raise ConfigError(f"layout must be 'life' in this config, got {self.layout!r}")
        integer(self.n_tyres, "n_tyres", 1, 1 << 20)
        integer(self.seed, "seed", 0, 2**63 - 1)
        integer(self.workers or 0, "workers", 0, 4096)
        self.tire_parameters = self.tire.parameters()
        sampling = {k: v for k, v in dict(self.sampling).items() if k != "wear_levels_mm"}
        self.tyre_plan = TyrePlan.from_config({**sampling, "wear_levels_mm": {"min": 0.0, "max": 0.0, "step": 1.0}},
                                              {"drives_per_tyre": 1}, self.tire_parameters)
        self.fleet_model = Fleet.from_config(self.fleet, self.vehicle)
        self.vehicle_model = self.fleet_model.one
        self.drive_plan = DrivePlan.from_config(self.cycle, self.drive, self.road, self.pressure,
                                                self.fleet.get("styles"))
        self.life_plan = LifePlan.from_config(self.life, self.tire_parameters)
        self.sensor_model = SensorModel.from_config(self.sensor)
        self.storage.check(self.tire_parameters.n_modes)
        self.slip.check()

    def data_config(self) -> dict:
        """The data-defining part (hashed into the plan)."""
        tire = {k: v for k, v in dataclasses.asdict(self.tire).items() if v is not None}
        sampling = {k: v for k, v in dict(self.sampling).items() if k != "wear_levels_mm"}
        keys = ("sensor", "vehicle", "fleet", "cycle", "drive", "road", "pressure", "life")
        return {"layout": "life", "tire": tire, "sampling": sampling, **{k: getattr(self, k) for k in keys},
                "slip": dataclasses.asdict(self.slip), "storage": dataclasses.asdict(self.storage),
                "n_tyres": self.n_tyres, "seed": self.seed}


ConfigStore.instance().store(name="generate_life_schema", node=GenerateLifeConfig)


def load_life(cfg) -> GenerateLifeConfig:
    """A composed life-generation config (DictConfig or plain dict) -> checked :class:`GenerateLifeConfig`."""
    if isinstance(cfg, GenerateLifeConfig):
        return cfg
    plain = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    known = {f.name for f in dataclasses.fields(GenerateLifeConfig)}
    check_keys(plain, "config", {"out_dir", "n_tyres", "seed", "tire", "sampling", "sensor", "vehicle", "fleet",
                                 "cycle", "drive", "road", "pressure", "life", "storage"}, known)
    check_keys(plain["tire"], "tire", set(), set(TIRE_KEYS) | {"name"})
    check_keys(plain["storage"], "storage", {"drives_per_shard", "n_angles", "load_grid"}, {"store_clean"})
    if "slip" in plain:
        check_keys(plain["slip"], "slip", set(), {"tolerance_N", "max_iterations"})
    return _to_object(GenerateLifeConfig, plain)


def _to_object(schema, plain):
    try:
        return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(schema), plain))
    except ConfigError:
        raise
    except Exception as err:  # an OmegaConf type error: name the key
        raise ConfigError(str(err).splitlines()[0] + f" (key {getattr(err, 'full_key', '?')})") from None
