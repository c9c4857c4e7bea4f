"""Bad configurations fail before any work, with a message naming the key."""

import pytest

from learn.config import ConfigError
from learn.dataset.generate import compose_config, run
from learn.dataset.job import build_job
from tests.helpers.apps import in_process


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("sampling.wear_levels_mm.max=11.0", "sampling.wear_levels_mm.max"),
        ("sampling.wear_levels_mm.values=[0,5,10.8]", "sampling.wear_levels_mm.values"),
        ("sampling.load_N.min=8000", "sampling.load_N.min"),
        ("sampling.speed_kmh.max=-5", "sampling.speed_kmh.max"),
        ("sampling.slip_ratio.braking.min=-1.5", "sampling.slip_ratio.braking.min"),
        ("+sampling.camber_deg=1", "sampling.camber_deg"),
        ("+bogus_key=1", "config.bogus_key"),
        ("+sensor.noise_ue=3", "sensor.noise_ue"),
        ("sensor.noise_ue_rms=-1", "sensor.noise_ue_rms"),
        ("sensor.offset_ue_rms=-0.5", "sensor.offset_ue_rms"),
        ("sensor.sample_rate_Hz=500", "sensor.sample_rate_Hz"),
        ("sampling.unitire_skew.max=0.3", "sampling.unitire_skew"),
        ("sampling.load_N.max=30000", "sampling.load_N.max"),
        ("sampling.stiffness_variation_pct.k_w_N_m2=-3", "sampling.stiffness_variation_pct.k_w_N_m2"),
        ("storage.n_angles=64", "storage.n_angles"),
        ("n_traces=0", "n_traces"),
        ("seed=-1", "seed"),
        ("workers=-2", "workers"),
        ("shard=99", "shard"),
        ("tire.l_m=-0.01", "tire.l_m"),
        ("+tire.width_mm=205", "tire.width_mm"),
        ("sampling.design=lhs", "sampling.design"),
    ],
)
def test_bad_config_names_key(tmp_path, override, key):
    cfg = compose_config([f"out_dir={tmp_path / 'd'}", "n_traces=8", "progress=false", override])
    with pytest.raises(ConfigError, match=key.replace(".", r"\.").replace("[", r"\[")):
        run(cfg)
    assert not (tmp_path / "d").exists(), "no work (not even the directory) before validation"


def test_unknown_override_is_refused_by_hydra():
    from hydra.errors import ConfigCompositionException

    with pytest.raises(ConfigCompositionException, match=r"sampling\.camber_deg"):
        compose_config(["sampling.camber_deg=1"])


def test_compose_inside_an_initialised_hydra():
    from hydra import initialize_config_dir

    from learn.data import CONF_DIR

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        assert compose_config(["n_traces=5"]).n_traces == 5


def test_defaults_are_valid_and_documented_sizes():
    job, options = build_job(compose_config())
    assert job.n_traces == 98304 and job.shard_size == 8192 and job.n_shards == 12
    assert job.plan.wear_levels_mm == tuple(0.5 * i for i in range(13))
    assert options["workers"] >= 1 and options["shard"] is None


def test_other_plan_in_out_dir_is_refused(tmp_path):
    base = [f"out_dir={tmp_path / 'd'}", "n_traces=8", "storage.shard_size=8",
            "storage.n_angles=128", "workers=1", "progress=false", "mlflow.enabled=false"]
    run(compose_config(base))
    with pytest.raises(ConfigError, match=r"sampling\.load_N\.max"):
        run(compose_config([*base, "sampling.load_N.max=6000"]))


def test_cli_exits_nonzero_naming_the_key(tmp_path, capsys, monkeypatch):
    proc = in_process("generate.py", f"out_dir={tmp_path / 'd'}", "sensor.noise_ue_rms=-2",
                      f"hydra.run.dir={tmp_path / 'h'}", capsys=capsys, monkeypatch=monkeypatch)
    assert proc.returncode != 0
    assert "sensor.noise_ue_rms" in proc.stderr + proc.stdout
    assert not (tmp_path / "d").exists()


def test_paper_tire_config_is_the_physics_default():
    """conf/tire/paper_205_55r16.yaml and physics.PAPER_205_55R16 are the same tyre."""
    from physics import PAPER_205_55R16

    job, _ = build_job(compose_config())
    assert job.tire == PAPER_205_55R16


def test_tire_config_follows_the_physics_table_one_to_one():
    """One tyre vocabulary: the schema's fields are exactly physics.CONFIG_KEYS, mapped alike."""
    import dataclasses

    from learn.dataset.schema import TireConfig
    from physics import CONFIG_KEYS

    fields = {f.name: f.metadata["field"] for f in dataclasses.fields(TireConfig) if "field" in f.metadata}
    assert fields == CONFIG_KEYS


def test_paper_exact_tire_selects_the_paper_model():
    job, _ = build_job(compose_config(["tire=paper_exact"]))
    assert (job.tire.footprint, job.tire.tread_shear) == ("constant", "slip_only")


@pytest.mark.parametrize(
    ("overrides", "key"),
    [  # converges at slip 0 and the top speed (the old check), not at every extreme slip ratio
        (["sampling.load_N.min=12000", "sampling.load_N.max=12000", "sampling.pressure_kPa.min=30",
          "sampling.pressure_kPa.max=30"], "sampling.load_N.max = 12000 N is too high for sampling.pressure_kPa.min"),
        # levels that the manifest's 6-digit keys would merge, and plans of millions of levels
        (["sampling.wear_levels_mm.values=[1.0000001,1.0000002]"], "sampling.wear_levels_mm.values"),
        (["sampling.wear_levels_mm.step=1e-7"], "sampling.wear_levels_mm.step"),
        (["sampling.wear_levels_mm.step=0.004"], "sampling.wear_levels_mm.step"),  # 1501 levels
        (["sensor.gain_error_pct_rms=30"], "sensor.gain_error_pct_rms"),  # 1 + g < 0 for 1 trace in 3000
        # 0.06 mm of tread left: the heavy corner fails because of the wear, and the message says so
        (["sampling.wear_levels_mm.values=[10.7]"], "at the deepest wear level 10.7 mm of sampling.wear_levels_mm"),
    ],
)
def test_plans_that_would_fail_or_merge_later_are_refused_up_front(tmp_path, overrides, key):
    cfg = compose_config([f"out_dir={tmp_path / 'd'}", "n_traces=8", "progress=false", *overrides])
    with pytest.raises(ConfigError, match=key.replace(".", r"\.").replace("[", r"\[")) as err:
        build_job(cfg)  # build_job, not run: with the old checks these would run (or hang) to the end
    assert "\n" not in str(err.value)


def test_the_corner_check_resolves_every_mode_of_the_tyre():
    """A tyre of 128 modes needs 258 angles: the up-front solve must not use a fixed, smaller grid."""
    job, _ = build_job(compose_config(["tire.n_modes=128", "storage.n_angles=512"]))
    assert job.tire.n_modes == 128


def test_close_but_distinct_wear_levels_are_kept():
    job, _ = build_job(compose_config(["sampling.wear_levels_mm.values=[1,1.001]", "sampling.wear_levels_mm.step=1"]))
    assert job.plan.wear_levels_mm == (1.0, 1.001)
    job, _ = build_job(compose_config(["sampling.wear_levels_mm.max=0.999", "sampling.wear_levels_mm.step=0.001"]))
    assert len(job.plan.wear_levels_mm) == 1000
