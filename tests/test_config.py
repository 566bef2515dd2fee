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


def test_quick_preset_is_a_small_fast_default_case():
    cfg = RunConfig.from_preset(quick=True)
    default = RunConfig.from_preset()
    # a fifth of the particles, sheared twice as fast, with at least 3 post-liquefaction cycles
    assert cfg.sample.n_particles <= default.sample.n_particles / 5
    assert cfg.shear_rate == pytest.approx(2 * default.shear_rate)
    assert 3 <= cfg.test.post_cycles <= 5
    # the same sample density and loading as the default case
    assert cfg.sample.target_dr == default.sample.target_dr and cfg.test.csr == default.test.csr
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


# ---- cache keys: a compatibility contract ---------------------------------------------------
# The expected keys below were computed with the hand-written sample_key()/prepared_key() of
# voidfabric.config on main at commit 0be4465 (before the pydantic models), by building each
# configuration listed in _KEY_CASES and printing both keys. The preparation cache of existing
# users and the study's samples are addressed by these dicts (hashed as JSON with sorted keys):
# a change of one is a change of the samples the cache serves, made on purpose. The prepared
# key of the default case is written out in full; the others as their differences from it;
# the sample key is the prepared key restricted to _SAMPLE_KEY_NAMES.
_DEFAULT_PREPARED_KEY = {
    "chunk_steps": 2000, "cloud_fraction": 0.45, "density": 2650.0, "dt": None,
    "dt_safety": 0.6, "e_tolerance": 0.002, "emax_friction": 1.0, "emin_friction": 0.0,
    "friction": 0.5, "local_damping": 0.02, "max_search_iterations": 14, "n_particles": 4000,
    "poisson": 0.3, "prep_local_damping": 0.3, "prep_strain_rate": 102.38251947232521,
    "r_max": 0.00045, "r_min": 0.00015, "seed": 1, "servo_gain": None,
    "consolidation_stress": 100000.0,
    "stress_tolerance": 0.005, "target_dr": 0.62, "thickness": 0.0006,
    "unbalanced_tolerance": 0.001, "viscous_damping": 0.0, "young": 70000000000.0,
}
_SAMPLE_KEY_NAMES = {
    "chunk_steps", "cloud_fraction", "density", "dt", "dt_safety", "emax_friction",
    "emin_friction", "n_particles", "poisson", "prep_local_damping", "prep_strain_rate",
    "r_max", "r_min", "seed", "servo_gain", "consolidation_stress", "stress_tolerance",
    "thickness",
    "unbalanced_tolerance", "viscous_damping", "young",
}
_QUICK_DIFF = {"e_tolerance": 0.004, "max_search_iterations": 8, "n_particles": 800, "seed": 7,
               "unbalanced_tolerance": 0.005}
_TINY = {"name": "tiny", "sample.n_particles": 40, "sample.target_dr": 0.8, "sample.seed": 3,
         "sample.prep_strain_rate": 300.0, "sample.unbalanced_tolerance": 1e-2,
         "sample.e_tolerance": 0.005, "sample.max_search_iterations": 8, "test.csr": 0.4,
         "test.post_cycles": 0, "test.max_cycles": 4, "numerics.chunk_steps": 500,
         "checkpoint_every": 0.2}
_TINY_DIFF = {"chunk_steps": 500, "e_tolerance": 0.005, "max_search_iterations": 8,
              "n_particles": 40, "prep_strain_rate": 300.0, "seed": 3, "target_dr": 0.8,
              "unbalanced_tolerance": 0.01}
# (sample, csr, quick, overrides) -> differences of the prepared key from the default case
_KEY_CASES = [
    *[(("Dr46", c, False, {}), {"target_dr": 0.46}) for c in (0.16, 0.18, 0.20)],
    *[(("Dr62", c, False, {}), {}) for c in (0.22, 0.25, 0.28)],
    *[(("Dr74", c, False, {}), {"target_dr": 0.74}) for c in (0.30, 0.35, 0.40)],
    (("Dr46", None, True, {}), dict(_QUICK_DIFF, target_dr=0.46)),
    (("Dr62", None, True, {}), _QUICK_DIFF),
    (("Dr74", None, True, {}), dict(_QUICK_DIFF, target_dr=0.74)),
    ((None, None, True, {}), _QUICK_DIFF),
    ((None, None, True, _TINY), _TINY_DIFF),
    ((None, None, True, dict(_TINY, **{"sample.target_dr": 0.3, "test.csr": 0.35})),
     dict(_TINY_DIFF, target_dr=0.3)),
    (("Dr62", 0.25, False, {"numerics.dt": 1e-8}), {"dt": 1e-08}),
    (("Dr62", 0.25, False, {"sample.thickness": 1e-3}), {"thickness": 0.001}),
    (("Dr62", 0.25, False, {"sample.servo_gain": 50.0}), {"servo_gain": 50.0}),
    (("Dr62", 0.25, False, {"sample.consolidation_stress": 200e3}),
     {"prep_strain_rate": 144.79074758768982, "consolidation_stress": 200000.0}),
    (("Dr62", 0.25, False, {"sample.prep_strain_rate": 10.0}), {"prep_strain_rate": 10.0}),
    (("Dr62", 0.25, False, {"material.young": 70000000000}), {}),
    (("Dr62", 0.25, False, {"test.sigma_v0": 150000, "sample.r_max": 0.5e-3}),
     {"prep_strain_rate": 115.74689136358135, "r_max": 0.0005,
      "consolidation_stress": 150000.0,
      "thickness": 0.00065}),
]


#: the preparation schedule with both settings automatic (the shear's timestep factor, the
#: model-free secant search): they are then left out of the keys; the default schedule adds
#: its two settings (sample key: prep_dt_safety; prepared: search_shape)
_OLD_SCHEDULE = {"sample.prep_dt_safety": "auto", "sample.search_shape": "auto"}
_NEW_SCHEDULE_KEY = {"prep_dt_safety": 0.6, "search_shape": 0.22}


@pytest.mark.parametrize("schedule", ["old", "new"])
@pytest.mark.parametrize("case, diff", _KEY_CASES, ids=lambda v: str(v)[:60])
def test_cache_keys_hold_the_parameters_of_the_sample(case, diff, schedule):
    sample, csr, quick, overrides = case
    if schedule == "old":
        overrides = dict(overrides, **_OLD_SCHEDULE)
    cfg = RunConfig.from_preset(sample, csr, quick=quick, **overrides)
    prepared = dict(_DEFAULT_PREPARED_KEY, **diff)
    sample_names = set(_SAMPLE_KEY_NAMES)
    if schedule == "new" and not quick:  # the quick preset states the automatic schedule
        prepared.update(_NEW_SCHEDULE_KEY)
        sample_names.add("prep_dt_safety")
    expected_sample = {k: v for k, v in prepared.items() if k in sample_names}
    # the cache hashes the JSON text: compare that (types too: 1.0 is not 1)
    assert json.dumps(cfg.prepared_key(), sort_keys=True) == json.dumps(prepared, sort_keys=True)
    assert json.dumps(cfg.sample_key(), sort_keys=True) == json.dumps(expected_sample,
                                                                      sort_keys=True)


def test_every_field_is_classified_for_the_keys_exactly_once():
    from voidfabric.config import KEY_CLASSES, SECTIONS

    places = [(None, RunConfig), *SECTIONS.items()]
    seen = set()
    for sec, model in places:
        for name, info in model.model_fields.items():
            if sec is None and name in SECTIONS:
                continue
            extra = info.json_schema_extra or {}
            assert extra.get("key") in KEY_CLASSES, (
                f"{sec}.{name}: say in its field whether it enters the sample key, the "
                "prepared key or the run only")
            seen.add((sec, name))
    groups = RunConfig.key_fields()
    listed = [p for kind in KEY_CLASSES for p in groups[kind]]
    assert len(listed) == len(set(listed)) == len(seen) and set(listed) == seen
    # key names are unique within the prepared key (it holds the sample key); fields added
    # later (key_if_set) are in it only when set
    cfg = RunConfig.from_preset(**{"sample.e_max": 0.3, "sample.e_min": 0.2})
    n_fields = len(groups["sample"]) + len(groups["prepared"])
    # void_ratio, limits_seed, preconsolidation_ratio and target_Z are None here, and
    # limits_particles is the sample's own size
    assert len(cfg.prepared_key()) == n_fields - 5


def test_a_field_changes_exactly_the_keys_of_its_class():
    # an independent check of the classification: perturb each field and watch the keys
    from voidfabric.config import SECTIONS

    base = RunConfig.from_preset()
    perturbed = {
        "material.young": 60e9, "material.poisson": 0.25, "material.density": 2600.0,
        "material.friction": 0.4, "material.local_damping": 0.05,
        "material.viscous_damping": 0.1, "sample.n_particles": 500, "sample.r_min": 0.1e-3,
        "sample.r_max": 0.5e-3, "sample.seed": 2, "sample.limits_seed": 3,
        "sample.limits_particles": 2000, "sample.thickness": 1e-3,
        "sample.target_dr": 0.5, "sample.name": "other", "sample.cloud_fraction": 0.4,
        "sample.consolidation_stress": 120e3, "sample.stress_tolerance": 0.01,
        "sample.unbalanced_tolerance": 2e-3, "sample.e_tolerance": 0.003,
        "sample.emax_friction": 0.9, "sample.emin_friction": 0.05,
        "sample.prep_local_damping": 0.2, "sample.prep_strain_rate": 50.0,
        "sample.max_search_iterations": 10, "sample.servo_gain": 20.0,
        "sample.prep_dt_safety": 0.5, "sample.search_shape": 0.3, "test.csr": 0.3,
        "test.sigma_v0": 90e3, "test.shear_rate": 5.0, "test.inertial_number": 2e-3,
        "test.rate_factor": 2.0, "test.liquefaction_threshold": 1e3, "test.post_cycles": 3,
        "test.max_strain": 0.5, "test.max_cycles": 50, "numerics.dt": 1e-8,
        "numerics.dt_safety": 0.2, "numerics.dt_floor_overlap": 1e-3,
        "numerics.chunk_steps": 1000, "numerics.threads": 2,
        "name": "x", "checkpoint_every": 60.0, "records.per_half_cycle_pre": 10,
        "records.per_half_cycle_post": 70, "records.snapshot_every_post": 10,
        "records.liquefaction_checks_per_half_cycle": 80,
        "records.schedule": {"series": {"kind": "every_steps", "period": 100}},
        "sample.void_ratio": 0.2, "sample.e_max": 0.3, "sample.e_min": 0.2,
        "sample.preconsolidation_ratio": 4.0, "sample.target_Z": 3.3,
        "sample.Z_tolerance": 0.05, "sample.max_Z_iterations": 4,
    }
    together = {"sample.e_max": {"sample.e_min": 0.1}, "sample.e_min": {"sample.e_max": 0.4}}
    sections = {f"{s}.{n}" for s, m in SECTIONS.items() for n in m.model_fields}
    # the protocol is chosen when a configuration is built, not perturbed: its values are
    # ordinary fields, checked here one by one
    assert sections | {"name", "checkpoint_every"} == set(perturbed), "perturb every field"
    # sigma_v0 is run-only but sets the automatic consolidation stress: pin that first
    base = base.with_overrides(**{"sample.consolidation_stress": 100e3})
    for dotted, value in perturbed.items():
        other = base.with_overrides(**{dotted: value}, **together.get(dotted, {}))
        sec, _, name = dotted.rpartition(".")
        model = SECTIONS[sec] if sec else RunConfig
        kind = model.model_fields[name].json_schema_extra["key"]
        changed_sample = other.sample_key() != base.sample_key()
        changed_prepared = other.prepared_key() != base.prepared_key()
        assert (changed_sample, changed_prepared) == {
            "sample": (True, True), "prepared": (False, True), "run": (False, False)}[kind], dotted


# ---- TOML written by a library ------------------------------------------------------------
@pytest.mark.parametrize("label", ['say "hi"', "back\\slash", "ünïcødé ε_d", "tab\there"])
def test_to_toml_escapes_strings(tmp_path, label):
    cfg = RunConfig.from_preset(**{"sample.name": label})
    p = tmp_path / "c.toml"
    p.write_text(cfg.to_toml(), encoding="utf-8")
    back = RunConfig.from_toml(p)
    assert back.sample.name == label and back == cfg


def test_run_name_with_quotes_and_unicode_roundtrips(tmp_path):
    cfg = RunConfig.from_preset(name='run "ä" \\ 1')
    p = tmp_path / "c.toml"
    p.write_text(cfg.to_toml(), encoding="utf-8")
    assert RunConfig.from_toml(p).case_name == 'run "ä" \\ 1'


@pytest.mark.parametrize("sample, csr, quick", [
    *[(s, c, False) for s in SAMPLES for c in CASES[s]], (None, None, True),
    *[(s, None, True) for s in SAMPLES]])
def test_to_toml_roundtrip_every_preset(tmp_path, sample, csr, quick):
    cfg = RunConfig.from_preset(sample, csr, quick=quick)
    p = tmp_path / "c.toml"
    p.write_text(cfg.to_toml(), encoding="utf-8")
    back = RunConfig.from_toml(p)
    assert back == cfg
    assert back.resolved() == cfg.resolved()
    assert back.prepared_key() == cfg.prepared_key()


def test_config_is_frozen():
    from pydantic import ValidationError

    cfg = RunConfig.from_preset()
    with pytest.raises(ValidationError):
        cfg.test.csr = 5.0
    assert cfg.test.csr == 0.25


def test_auto_stands_for_none(tmp_path):
    p = tmp_path / "a.toml"
    p.write_text('[numerics]\ndt = "auto"\nthreads = "auto"\n[sample]\nthickness = "Auto"\n')
    cfg = RunConfig.from_toml(p)
    assert cfg.numerics.dt is None and cfg.numerics.threads is None
    assert cfg.sample.thickness is None and cfg.thickness == pytest.approx(0.6e-3)


def test_numpy_numbers_from_python_are_accepted_but_not_numpy_booleans():
    import numpy as np

    cfg = RunConfig.from_preset(csr=np.float64(0.2), particles=np.int64(500))
    assert cfg.test.csr == 0.2 and type(cfg.sample.n_particles) is int
    with pytest.raises(ConfigError, match="boolean"):
        RunConfig.from_preset(particles=np.bool_(True))


# ---- user errors as one line -------------------------------------------------------
def test_binary_toml_is_one_line(tmp_path):
    p = tmp_path / "bin.toml"
    p.write_bytes(b"\xff\xfe\x00\x01\x89PNG binary")
    with pytest.raises(ConfigError) as info:
        RunConfig.from_toml(p)
    msg = str(info.value)
    assert "\n" not in msg and str(p) in msg and "UTF-8" in msg


@pytest.mark.parametrize("text", ["[sample]\nn_particles = true\n", "[test]\ncsr = true\n",
                                  "[numerics]\nthreads = false\n", "checkpoint_every = true\n",
                                  "[numerics]\ndt = true\n"])
def test_toml_booleans_are_not_numbers(tmp_path, text):
    msg = _err(tmp_path, text)
    assert "= True" in msg or "= False" in msg
    assert "a boolean is not a number" in msg


def test_huge_n_particles_is_refused(tmp_path):
    msg = _err(tmp_path, "[sample]\nn_particles = 1000000000\n")
    assert "sample.n_particles" in msg and "1000000000" in msg


def test_n_particles_beyond_the_memory_is_refused(monkeypatch):
    import voidfabric.config as config

    cfg = RunConfig.from_preset(particles=2_000_000)
    need = 2_000_000 * config.BYTES_PER_PARTICLE
    cfg.check_memory(available=2 * need)  # fits
    with pytest.raises(ConfigError, match=r"sample\.n_particles = 2000000: needs about"):
        cfg.check_memory(available=need)
    monkeypatch.setattr(config, "physical_memory", lambda: need)
    with pytest.raises(ConfigError, match="GB"):
        RunConfig.from_preset(particles=2_000_000)


def _resolved_json():
    return json.loads(json.dumps(RunConfig.from_preset(particles=500).resolved()))


@pytest.mark.parametrize("edit, field", [
    (lambda d: d["sample"].__setitem__("n_particles", "500"), "sample.n_particles"),
    (lambda d: d["test"].__setitem__("csr", True), "test.csr"),
    (lambda d: d["sample"].__setitem__("seed", True), "sample.seed"),
    (lambda d: d.__setitem__("test", 3), "[test]"),
    (lambda d: d["numerics"].__setitem__("threads", [1]), "numerics.threads"),
    (lambda d: d["records"].__setitem__("per_half_cycle_pre", 8.5), "records.per_half_cycle_pre"),
])
def test_wrong_types_in_config_json_name_the_file(tmp_path, edit, field):
    d = _resolved_json()
    edit(d)
    path = str(tmp_path / "run" / "config.json")
    with pytest.raises(ConfigError) as info:
        RunConfig.from_resolved(d, source=path)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(path + ": ") and field in msg


def test_config_json_that_is_not_a_table(tmp_path):
    with pytest.raises(ConfigError, match="expected a table"):
        RunConfig.from_resolved([1, 2], source="x/config.json")


def test_config_json_with_the_run_store_additions_loads():
    old = _resolved_json()
    old.update(versions={"voidfabric": "0.1.0"}, store_format=1)
    back = RunConfig.from_resolved(old)
    assert back.sample.n_particles == 500 and back.prepared_key() == RunConfig.from_preset(
        particles=500).prepared_key()


# ---- the target as a void ratio or with stated limits --------------------------
def test_target_from_dr_by_default():
    cfg = RunConfig.from_preset("Dr46")
    assert cfg.sample.target_from == "dr" and cfg.resolved()["sample"]["target_from"] == "dr"
    assert cfg.sample.void_ratio is None and cfg.sample.e_max is None
    assert cfg.target_text == "Dr 46 %"


def test_target_void_ratio_replaces_the_preset_dr(tmp_path):
    p = tmp_path / "e.toml"
    p.write_text('preset = "Dr74"\n[sample]\nvoid_ratio = 0.21\n')
    cfg = RunConfig.from_toml(p)
    assert cfg.sample.void_ratio == 0.21 and cfg.sample.target_dr is None
    assert cfg.sample.target_from == "void_ratio" and cfg.test.csr == 0.35
    res = cfg.resolved()
    assert res["sample"]["target_from"] == "void_ratio" and res["sample"]["target_dr"] is None
    key = cfg.prepared_key()
    assert key["void_ratio"] == 0.21 and key["target_dr"] is None
    back = RunConfig.from_resolved(json.loads(json.dumps(res)))
    # (from_resolved keeps the resolved automatic values: compare what a run stores)
    assert back.resolved() == res and back.prepared_key() == key
    p2 = tmp_path / "again.toml"
    p2.write_text(cfg.to_toml())
    assert RunConfig.from_toml(p2) == cfg
    assert cfg.target_text == "e 0.21"
    # a Dr stated later replaces the void ratio again
    dr = cfg.with_overrides(dr=0.5)
    assert dr.sample.void_ratio is None and dr.sample.target_from == "dr"
    assert RunConfig.from_dict({"sample": {"void_ratio": 0.3}}).sample.target_dr is None


def test_target_with_stated_limits():
    cfg = RunConfig.from_preset("Dr62", **{"sample.e_max": 0.26, "sample.e_min": 0.16})
    assert cfg.sample.target_from == "stated_limits" and cfg.sample.target_dr == 0.62
    key = cfg.prepared_key()
    assert (key["e_max"], key["e_min"], key["target_dr"]) == (0.26, 0.16, 0.62)
    assert cfg.sample_key() == RunConfig.from_preset("Dr62").sample_key()
    assert cfg.target_text == "Dr 62 % of the stated e 0.26-0.16"
    back = RunConfig.from_resolved(json.loads(json.dumps(cfg.resolved())))
    assert back.resolved() == cfg.resolved() and back.prepared_key() == key


@pytest.mark.parametrize("text, fields", [
    ("[sample]\ne_max = 0.3\n", ("sample.e_max = 0.3", "sample.e_min", "both")),
    ("[sample]\ne_min = 0.2\n", ("sample.e_min = 0.2", "sample.e_max", "both")),
    ("[sample]\ne_max = 0.2\ne_min = 0.3\n", ("sample.e_max = 0.2", "sample.e_min = 0.3")),
    ("[sample]\ne_max = 0.2\ne_min = 0.2\n", ("sample.e_max = 0.2", "sample.e_min = 0.2")),
    ("[sample]\ne_max = 0.3\ne_min = 0\n", ("sample.e_min = 0",)),
    ("[sample]\nvoid_ratio = -0.1\n", ("sample.void_ratio = -0.1",)),
    ("[sample]\nvoid_ratio = 0.2\ntarget_dr = 0.5\n",
     ("sample.void_ratio = 0.2", "sample.target_dr = 0.5", "one way")),
    ("[sample]\nvoid_ratio = 0.2\ne_max = 0.3\ne_min = 0.1\n",
     ("sample.void_ratio = 0.2", "sample.e_max = 0.3", "one way")),
    ('[sample]\ntarget_dr = "auto"\n', ("sample.target_dr = None", "sample.void_ratio")),
])
def test_target_ways_refused(tmp_path, text, fields):
    msg = _err(tmp_path, text)
    for f in fields:
        assert f in msg


def test_the_shear_floor_defaults_to_1e4_and_the_quick_preset_keeps_1e3():
    """The package's shear timestep floor (docs/dt_factor.md section 6); the quick preset
    keeps the one it was chosen with (docs/quick.md)."""
    assert RunConfig.from_preset().numerics.dt_floor_overlap == 1e-4
    assert RunConfig.from_preset(quick=True).numerics.dt_floor_overlap == 1e-3
    with pytest.raises(ConfigError, match="dt_floor_overlap"):
        RunConfig.from_preset(**{"numerics.dt_floor_overlap": 0.5})
