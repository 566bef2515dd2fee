"""RunConfig: defaults, presets, TOML, overrides and every kind of configuration error."""

from __future__ import annotations

import json
import math

import pytest

from voidfabric.config import CASES, SAMPLES, RunConfig
from voidfabric.errors import ConfigError


def test_defaults_are_the_headline_case():
    cfg = RunConfig.from_preset()
    assert cfg.sample.name == "Dr62" and cfg.sample.target_dr == 0.62
    assert cfg.test.csr == 0.25 and cfg.sample.n_particles == 4000
    assert cfg.test.post_cycles == 10
    assert cfg.material.young == 70e9 and cfg.material.poisson == 0.3
    assert cfg.material.density == 2650.0 and cfg.material.friction == 0.5
    assert cfg.sample.r_min == 0.15e-3 and cfg.sample.r_max == 0.45e-3
    assert cfg.test.sigma_v0 == 100e3 and cfg.test.liquefaction_threshold == 0.5e3
    assert cfg.records.per_half_cycle_post >= 50
    # thickness = mean diameter, d50 = median diameter (uniform by number)
    assert cfg.thickness == pytest.approx(0.6e-3)
    assert cfg.d50 == pytest.approx(0.6e-3)


def test_default_shear_rate_has_inertial_number_1e_3():
    cfg = RunConfig.from_preset()
    assert cfg.inertial_number_v0 == pytest.approx(1e-3)
    assert cfg.shear_rate == pytest.approx(1e-3 / (0.6e-3 * math.sqrt(2650 / 100e3)))
    half = cfg.with_overrides(rate_factor=0.5)
    assert half.shear_rate == pytest.approx(0.5 * cfg.shear_rate)
    assert half.case_name.endswith("_rate0.5")


@pytest.mark.parametrize("sample", list(SAMPLES))
def test_the_nine_cases(sample):
    for csr in CASES[sample]:
        cfg = RunConfig.from_preset(sample, csr)
        assert cfg.sample.target_dr == SAMPLES[sample]
        assert cfg.test.csr == csr
        assert cfg.tau_cyc == pytest.approx(csr * 100e3)
        assert cfg.case_name == f"{sample}_CSR{csr:g}_N4000_s1"


def test_quick_preset_is_small_loose_and_fast():
    cfg = RunConfig.from_preset(quick=True)
    assert cfg.sample.n_particles <= 500
    assert cfg.sample.target_dr <= 0.5
    assert cfg.test.csr >= 0.2
    assert cfg.test.post_cycles <= 5
    assert cfg.case_name == "quick"


def test_overrides_short_and_dotted():
    cfg = RunConfig.from_preset("Dr74", 0.4, particles=1000, post_cycles=3, seed=9,
                                **{"numerics.dt": 1e-8, "test.max_strain": 0.5})
    assert cfg.sample.n_particles == 1000 and cfg.test.post_cycles == 3
    assert cfg.sample.seed == 9 and cfg.numerics.dt == 1e-8 and cfg.test.max_strain == 0.5


def test_resolved_is_json_and_roundtrips():
    cfg = RunConfig.from_preset("Dr46", 0.18, particles=500)
    res = cfg.resolved()
    text = json.dumps(res)
    assert "shear_rate" in res["test"] and res["test"]["shear_rate"] > 0
    assert res["sample"]["thickness"] == pytest.approx(0.6e-3)
    back = RunConfig.from_resolved(json.loads(text))
    assert back.resolved() == res
    assert back.prepared_key() == cfg.prepared_key()


def test_toml_file(tmp_path):
    p = tmp_path / "case.toml"
    p.write_text('preset = "Dr74"\nname = "mine"\n[test]\ncsr = 0.3\npost_cycles = 2\n'
                 '[sample]\nn_particles = 800\n')
    cfg = RunConfig.from_toml(p)
    assert cfg.sample.target_dr == 0.74 and cfg.test.csr == 0.3
    assert cfg.sample.n_particles == 800 and cfg.case_name == "mine"
    assert cfg.source == str(p)
    again = tmp_path / "again.toml"
    again.write_text(cfg.to_toml())
    assert RunConfig.from_toml(again).resolved() == cfg.resolved()


def test_example_files_are_valid():
    from pathlib import Path

    examples = Path(__file__).resolve().parents[1] / "examples"
    files = sorted(examples.glob("*.toml"))
    assert files, "examples/*.toml missing"
    for f in files:
        RunConfig.from_toml(f)


# ---- errors: one line naming file, field and value -----------------------------------------
def _err(tmp_path, text):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError) as info:
        RunConfig.from_toml(p)
    msg = str(info.value)
    assert "\n" not in msg
    assert str(p) in msg
    return msg


def test_unknown_key_with_suggestion(tmp_path):
    msg = _err(tmp_path, "[test]\ncrs = 0.2\n")
    assert "'test.crs'" in msg and "did you mean 'test.csr'" in msg


def test_unknown_section_with_suggestion(tmp_path):
    msg = _err(tmp_path, "[sampel]\nseed = 3\n")
    assert "sampel" in msg and "did you mean 'sample'" in msg


def test_unknown_top_level_key(tmp_path):
    msg = _err(tmp_path, "chekpoint_every = 3\n")
    assert "chekpoint_every" in msg and "checkpoint_every" in msg


def test_unknown_preset(tmp_path):
    msg = _err(tmp_path, 'preset = "Dr64"\n')
    assert "Dr64" in msg


def test_wrong_type(tmp_path):
    msg = _err(tmp_path, '[sample]\nn_particles = "many"\n')
    assert "sample.n_particles" in msg and "'many'" in msg
    msg = _err(tmp_path, "[sample]\nn_particles = 10.5\n")
    assert "integer" in msg


def test_invalid_toml(tmp_path):
    msg = _err(tmp_path, "[test\ncsr = \n")
    assert "TOML" in msg


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="no such configuration file"):
        RunConfig.from_toml(tmp_path / "nope.toml")


@pytest.mark.parametrize("text, field, value", [
    ("[test]\ncsr = 1.0\n", "test.csr", "1.0"),
    ("[test]\ncsr = 0\n", "test.csr", "0"),
    ("[test]\ncsr = -0.2\n", "test.csr", "-0.2"),
    ("[material]\nyoung = -1\n", "material.young", "-1"),
    ("[material]\npoisson = 0.5\n", "material.poisson", "0.5"),
    ("[material]\nfriction = -0.1\n", "material.friction", "-0.1"),
    ("[material]\nlocal_damping = 1.0\n", "material.local_damping", "1.0"),
    ("[sample]\nn_particles = 1\n", "sample.n_particles", "1"),
    ("[sample]\ntarget_dr = 1.2\n", "sample.target_dr", "1.2"),
    ("[sample]\nr_min = 0\n", "sample.r_min", "0"),
    ("[sample]\ncloud_fraction = 0.7\n", "sample.cloud_fraction", "0.7"),
    ("[test]\npost_cycles = -1\n", "test.post_cycles", "-1"),
    ("[test]\nmax_strain = 0\n", "test.max_strain", "0"),
    ("[records]\nper_half_cycle_post = 20\n", "records.per_half_cycle_post", "20"),
    ("[numerics]\ndt = -1e-8\n", "numerics.dt", "-1e-08"),
    ("[numerics]\ndt_safety = 2\n", "numerics.dt_safety", "2"),
    ("checkpoint_every = 0\n", "checkpoint_every", "0"),
    ("[test]\ninertial_number = 0.5\n", "test.inertial_number", "0.5"),
])
def test_out_of_range(tmp_path, text, field, value):
    msg = _err(tmp_path, text)
    assert field in msg and value in msg


@pytest.mark.parametrize("text, fields", [
    ("[sample]\nr_min = 0.5e-3\nr_max = 0.4e-3\n", ("sample.r_min", "sample.r_max")),
    ("[sample]\nemax_friction = 0.0\nemin_friction = 0.1\n",
     ("sample.emax_friction", "sample.emin_friction")),
    ("[test]\nliquefaction_threshold = 2e5\n",
     ("test.liquefaction_threshold", "test.sigma_v0")),
    ("[records]\nper_half_cycle_pre = 100\nliquefaction_checks_per_half_cycle = 50\n",
     ("records.liquefaction_checks_per_half_cycle",)),
])
def test_impossible_combinations(tmp_path, text, fields):
    msg = _err(tmp_path, text)
    for f in fields:
        assert f in msg


def test_errors_from_python_overrides():
    with pytest.raises(ConfigError, match="did you mean 'particles'"):
        RunConfig.from_preset(particls=3)
    with pytest.raises(ConfigError, match=r"test\.csr = 1\.5"):
        RunConfig.from_preset(csr=1.5)
    with pytest.raises(ConfigError, match="Dr50"):
        RunConfig.from_preset("Dr50")
    with pytest.raises(ConfigError, match="did you mean 'test.csr'"):
        RunConfig.from_preset(**{"test.crs": 0.2})
