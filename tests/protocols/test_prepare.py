"""Preparation: the cloud, the consolidation servo, e_max / e_min, the density search, caching,
progress saved inside the stages, and the refusals of impossible samples."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pytest

from voidfabric.config import RunConfig
from voidfabric.io.datafile import read_data
from voidfabric.protocols import prepare as prep
from voidfabric.protocols.cloud import make_cloud
from voidfabric.protocols.prepare import (
    PreparationError,
    PreparationWarning,
    ServoSettings,
    _fresh,
    cache_dir,
    consolidate,
    prepare_sample,
    void_ratio_limits,
)
from voidfabric.testing.packings import dense_packing

#: sha256 of (cell, positions, radii) as little-endian float64, computed on main before the
#: generators were merged (commit 0be4465): the study's samples must stay exactly as they were
CLOUD_SHA256 = {
    (40, 1): "2ee94a6267305184a96010ed62518b6467b90ccb800713de35d2ed83c1da1483",
    (300, 7): "9097b892a7252152c4278b608c144a0ecf17591f431de5a26888d34a0aef79b9",
    (4000, 1): "6e8cb899abb0a5fbf95975d8fa8667cc8831c07175e7c5175eb56b63c2ae4e57",
}


class Stop(Exception):
    """Raised from a progress callback to interrupt a preparation."""


def _cloud_sha(n: int, seed: int) -> str:
    c = make_cloud(n, 0.15e-3, 0.45e-3, 0.45, seed)
    h = hashlib.sha256()
    for a in (c.cell, c.positions, c.radii):
        h.update(np.ascontiguousarray(a, dtype="<f8").tobytes())
    return h.hexdigest()


def _same_state(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    for k, v in a.items():
        if isinstance(v, np.ndarray):
            np.testing.assert_array_equal(v, b[k], err_msg=k)
            assert v.dtype == np.asarray(b[k]).dtype, k
        else:
            assert v == b[k], k


@pytest.mark.parametrize("n, seed", [(40, 1), (300, 7)])
def test_cloud_unchanged(n, seed):
    assert _cloud_sha(n, seed) == CLOUD_SHA256[(n, seed)]


@pytest.mark.slow
def test_cloud_unchanged_default_size():
    assert _cloud_sha(4000, 1) == CLOUD_SHA256[(4000, 1)]


def test_cloud_is_seeded_nonoverlapping_and_square():
    a = make_cloud(200, 0.15e-3, 0.45e-3, 0.4, seed=5)
    b = make_cloud(200, 0.15e-3, 0.45e-3, 0.4, seed=5)
    c = make_cloud(200, 0.15e-3, 0.45e-3, 0.4, seed=6)
    np.testing.assert_array_equal(a.positions, b.positions)
    assert not np.array_equal(a.positions, c.positions)
    assert a.cell[0, 0] == a.cell[1, 1] and a.cell[0, 1] == 0 == a.cell[1, 0]
    assert a.radii.min() >= 0.15e-3 and a.radii.max() <= 0.45e-3
    assert 1.0 / (1.0 + a.void_ratio) == pytest.approx(0.4)
    side = a.cell[0, 0]
    d = a.positions[:, None, :] - a.positions[None, :, :]
    d -= side * np.round(d / side)
    dist = np.hypot(d[..., 0], d[..., 1])
    np.fill_diagonal(dist, np.inf)
    assert np.all(dist >= a.radii[:, None] + a.radii[None, :])


def test_servo_reaches_target_stress(tiny_cfg):
    s = tiny_cfg.sample
    cloud = make_cloud(s.n_particles, s.r_min, s.r_max, s.cloud_fraction, s.seed)
    sim = _fresh(tiny_cfg, cloud, 0.3, s.prep_local_damping)
    info = consolidate(sim, tiny_cfg)
    p0 = tiny_cfg.consolidation_stress
    m = sim.measure()
    assert abs(m.stress[0, 0] / p0 - 1) < s.stress_tolerance
    assert abs(m.stress[1, 1] / p0 - 1) < s.stress_tolerance
    assert m.unbalanced_force < s.unbalanced_tolerance
    assert np.all(sim.L == 0)
    assert info["void_ratio"] == pytest.approx(sim.to_snapshot().void_ratio)


def test_dense_packing_uses_the_study_cloud_and_servo():
    snap = dense_packing(40, seed=1, pressure=50e3, tol=0.02, unbalanced=1e-2, max_rate=300.0)
    cloud = make_cloud(40, 0.15e-3, 0.45e-3, 0.45, 1)
    np.testing.assert_array_equal(np.sort(snap.radii), np.sort(cloud.radii))
    assert snap.void_ratio < cloud.void_ratio  # compacted
    assert np.all(snap.velocities == 0)


def test_limits_and_density_search(tiny_cfg, tiny_prepared, private_cache):
    info = tiny_prepared.info
    assert info["e_max"] > info["e_min"] > 0
    e_t = info["e_max"] - tiny_cfg.sample.target_dr * (info["e_max"] - info["e_min"])
    assert info["e_target"] == pytest.approx(e_t)
    assert info["target"]["target_from"] == tiny_cfg.sample.target_from == "dr"
    assert info["search_converged"] and info["warnings"] == []
    assert abs(info["e_prepared"] - e_t) <= tiny_cfg.sample.e_tolerance
    assert tiny_cfg.sample.emin_friction <= info["prep_friction"] <= tiny_cfg.sample.emax_friction
    # shearing friction restored, re-equilibrated at p0
    eq = info["equilibrium"]
    p0 = tiny_cfg.consolidation_stress
    assert abs(eq["sigma_xx"] / p0 - 1) < tiny_cfg.sample.stress_tolerance
    assert abs(eq["sigma_yy"] / p0 - 1) < tiny_cfg.sample.stress_tolerance
    assert eq["unbalanced_force"] < tiny_cfg.sample.unbalanced_tolerance
    sim = tiny_prepared.simulation()
    assert sim.friction == tiny_cfg.material.friction
    assert sim.material.local_damping == tiny_cfg.material.local_damping
    assert prep.void_ratio_of(sim) == pytest.approx(info["e_final"])
    # cached, and reused bit for bit; no progress file left behind
    assert str(cache_dir()) == str(private_cache)
    assert not list(private_cache.rglob("*.partial"))
    limits = void_ratio_limits(tiny_cfg)
    assert limits.cached and limits.e_max == info["e_max"]
    again = prepare_sample(tiny_cfg)
    assert again.info["cached"]
    _same_state(tiny_prepared.state, again.state)


def _interrupted_until_done(cfg, every_calls: int, max_tries: int = 200):
    """Prepare ``cfg``, raising from the progress callback every ``every_calls`` calls."""
    calls = {"n": 0}
    first_steps: list[tuple[str, int]] = []
    state = {"fresh": True}

    def progress(info):
        if state["fresh"]:
            first_steps.append((info.phase, info.steps))
            state["fresh"] = False
        calls["n"] += 1
        if calls["n"] % every_calls == 0:
            raise Stop

    for tries in range(max_tries):
        state["fresh"] = True
        try:
            return prepare_sample(cfg, progress=progress, checkpoint_every=1e9), tries, \
                first_steps
        except Stop:
            continue
    raise AssertionError("the preparation never finished")


def test_interrupted_stage_continues_bit_identically(tiny_cfg, tiny_prepared, tmp_path,
                                                     monkeypatch):
    """The e_max compaction interrupted every 4 chunks (a stage lasts ~30) still finishes,
    with the same result as an uninterrupted one, bit for bit."""
    monkeypatch.setenv("VOIDFABRIC_CACHE", str(tmp_path))
    calls = {"n": 0}
    firsts: list[int] = []
    fresh = {"v": True}

    class Reached(Exception):
        pass

    def progress(info):
        if info.phase != "e_max":
            raise Reached
        if fresh["v"]:
            firsts.append(info.steps)
            fresh["v"] = False
        calls["n"] += 1
        if calls["n"] % 4 == 0:
            raise Stop

    for _ in range(100):
        fresh["v"] = True
        try:
            void_ratio_limits(tiny_cfg, progress=progress, checkpoint_every=1e9)
        except Stop:
            continue
        except Reached:
            break
    assert len(firsts) >= 3 and firsts == sorted(firsts) and firsts[-1] > firsts[0]
    # each compaction keeps its own progress file: e_max's holds its result
    (part,) = tmp_path.rglob("*-e_max.partial")
    data = read_data(part, kind=prep.PARTIAL_KIND, versions=(prep.PARTIAL_VERSION,))
    assert data["done"]["e_max"] == tiny_prepared.info["limits"]["emax"]


@pytest.mark.slow
def test_interrupted_preparation_ends_in_the_same_state(tiny_cfg, tiny_prepared, tmp_path,
                                                        monkeypatch):
    """Interrupted many times inside its stages (more often than a stage lasts), the
    preparation still advances and ends in the uninterrupted state bit for bit."""
    monkeypatch.setenv("VOIDFABRIC_CACHE", str(tmp_path))
    prepared, tries, first = _interrupted_until_done(tiny_cfg, every_calls=3)
    assert tries >= 5
    # every restart continued inside a stage (its first chunk ends past the first chunk)
    chunk = tiny_cfg.numerics.chunk_steps
    assert sum(steps > chunk for _, steps in first[1:]) >= 3
    _same_state(prepared.state, tiny_prepared.state)
    ref = tiny_prepared.info
    for k in ("e_max", "e_min", "e_prepared", "e_final", "prep_friction", "search_history",
              "equilibrium", "steps"):
        assert prepared.info[k] == ref[k], k
    assert not list(tmp_path.rglob("*.partial"))


def test_progress_file_is_plain_data_and_checked(tiny_cfg, tmp_path, monkeypatch):
    monkeypatch.setenv("VOIDFABRIC_CACHE", str(tmp_path))
    calls = {"n": 0}

    def progress(info):
        calls["n"] += 1
        if calls["n"] == 2:
            raise Stop

    with pytest.raises(Stop):
        void_ratio_limits(tiny_cfg, progress=progress)
    (part,) = tmp_path.rglob("*.partial")
    data = read_data(part, kind=prep.PARTIAL_KIND, versions=(prep.PARTIAL_VERSION,))
    assert data["current"]["stage"] == "e_max"
    assert data["current"]["steps"] == 2 * tiny_cfg.numerics.chunk_steps
    # a damaged file is not used (a warning), the stage starts afresh
    part.write_bytes(part.read_bytes()[:-40] + b"\0" * 40)
    with pytest.warns(PreparationWarning, match="not used"):
        with pytest.raises(Stop):
            calls["n"] = 0
            void_ratio_limits(tiny_cfg, progress=progress)


@pytest.mark.slow
def test_sigkilled_preparation_resumes_bit_identically(tiny_cfg, tiny_prepared, tmp_path):
    """SIGKILL a preparing subprocess at several moments; the last one finishes bit for bit."""
    code = textwrap.dedent(f"""
        import sys
        sys.path[:0] = [{os.path.dirname(__file__)!r},  # conftest, and the tinycase it imports
                        {os.path.dirname(os.path.dirname(__file__))!r}]
        import numpy as np
        from conftest import TINY
        from voidfabric.config import RunConfig
        from voidfabric.protocols.prepare import prepare_sample
        cfg = RunConfig.from_preset(quick=True, **TINY)
        def progress(info):
            print(info.phase, info.steps, flush=True)
        p = prepare_sample(cfg, progress=progress, checkpoint_every=0.0)
        np.savez(sys.argv[1], **{{k: v for k, v in p.state.items()
                                 if isinstance(v, np.ndarray)}})
        print("done", flush=True)
    """)
    env = dict(os.environ, VOIDFABRIC_CACHE=str(tmp_path / "cache"))
    out = tmp_path / "state.npz"
    rng = np.random.default_rng(11)
    kills, last = 0, -1
    for attempt in range(5):  # four kills at random chunks, then a run to the end
        proc = subprocess.Popen([sys.executable, "-c", code, str(out)], env=env,
                                stdout=subprocess.PIPE, text=True)
        target = int(rng.integers(5, 60)) if attempt < 4 else -1
        lines = 0
        for line in proc.stdout:
            if line.startswith("done"):
                break
            lines += 1
            if lines == 1:  # it continued where the last one was killed, not from 0
                phase, steps = line.rsplit(" ", 1)
                assert (phase, int(steps)) != ("e_max", tiny_cfg.numerics.chunk_steps) or \
                    attempt == 0
            if lines == target:
                os.kill(proc.pid, signal.SIGKILL)
                kills += 1
                break
        proc.wait()
        if attempt < 4:
            assert proc.returncode == -signal.SIGKILL  # the kill hit a running process
        else:
            assert proc.returncode == 0
        last = proc.returncode
    assert kills == 4 and last == 0
    with np.load(out) as z:
        for k in z.files:
            np.testing.assert_array_equal(z[k], tiny_prepared.state[k], err_msg=k)


def test_limits_seed_shares_one_clouds_limits(tiny_cfg, tiny_prepared, private_cache):
    """Another seed naming tiny_cfg's seed as its limits_seed gets that cloud's e_max and
    e_min from the cache (no compaction runs: a progress callback would see one), so both
    seeds aim at one void ratio; without it the other seed's own cloud gives other limits."""
    own = tiny_cfg.sample.seed
    other = tiny_cfg.with_overrides(**{"sample.seed": own + 1, "sample.limits_seed": own})
    assert other.prepared_key()["limits_seed"] == own
    assert "limits_seed" not in tiny_cfg.prepared_key()  # auto: earlier keys unchanged

    def no_compaction(info):
        raise AssertionError(f"a limits compaction ran: {info.phase}")

    shared = void_ratio_limits(other, progress=no_compaction)
    assert shared.cached
    assert (shared.e_max, shared.e_min) == (tiny_prepared.info["e_max"],
                                             tiny_prepared.info["e_min"])
    assert shared.key["seed"] == own
    mine = void_ratio_limits(tiny_cfg.with_overrides(**{"sample.seed": own + 1}))
    assert mine.key["seed"] == own + 1
    assert mine.e_max != shared.e_max


def test_a_larger_sample_takes_the_reference_clouds_limits(tiny_cfg, tiny_prepared):
    """A sample larger than sample.limits_particles aims at the e_max and e_min of the cloud
    of that many disks (same seed, same size distribution): the cached pair of the smaller
    sample, no compaction of its own; its prepared key says so, and the sample itself has all
    its disks. The default reference size leaves every sample up to it on its own cloud."""
    n = tiny_cfg.sample.n_particles
    big = tiny_cfg.with_overrides(**{"sample.n_particles": 2 * n, "sample.limits_particles": n})
    assert big.limits_particles == n and big.prepared_key()["limits_particles"] == n

    def no_compaction(info):
        raise AssertionError(f"a limits compaction ran: {info.phase}")

    shared = void_ratio_limits(big, progress=no_compaction)
    assert shared.cached and shared.key["n_particles"] == n
    assert (shared.e_max, shared.e_min) == (tiny_prepared.info["e_max"],
                                             tiny_prepared.info["e_min"])
    prepared = prepare_sample(big)
    assert prepared.info["e_max"] == shared.e_max and prepared.info["e_min"] == shared.e_min
    assert prepared.simulation().n == 2 * n
    # its own cloud's limits are another pair, under the key such a sample always had
    own = big.with_overrides(**{"sample.limits_particles": 2 * n})
    assert "limits_particles" not in own.prepared_key()
    assert void_ratio_limits(own).e_min != shared.e_min


def test_the_default_reference_size():
    from voidfabric.config import LIMITS_PARTICLES

    for n, expect in ((1000, 1000), (LIMITS_PARTICLES, LIMITS_PARTICLES),
                      (16000, LIMITS_PARTICLES)):
        cfg = RunConfig.from_preset(**{"sample.n_particles": n})
        assert cfg.limits_particles == expect
        assert ("limits_particles" in cfg.prepared_key()) == (expect != n)
        assert "limits_particles" not in cfg.sample_key()  # the cloud does not depend on it
        assert cfg.resolved()["sample"]["limits_particles"] == expect
    # a run's config.json keeps the resolved value, and the key it gives
    cfg = RunConfig.from_preset(**{"sample.n_particles": 16000})
    back = RunConfig.from_resolved(cfg.resolved())
    assert back.limits_particles == LIMITS_PARTICLES
    assert back.prepared_key() == cfg.prepared_key()


def test_limits_too_close_are_refused(tiny_cfg):
    tol = tiny_cfg.sample.e_tolerance
    prep.check_limits_range(tiny_cfg, 0.30, 0.30 - prep.MIN_RANGE_TOLERANCES * tol)
    for e_min in (0.30, 0.30 - 0.99 * prep.MIN_RANGE_TOLERANCES * tol, float("nan")):
        with pytest.raises(PreparationError, match="too small a sample"):
            prep.check_limits_range(tiny_cfg, 0.30, e_min)


@pytest.mark.slow
def test_too_small_sample_is_refused(tmp_path, monkeypatch):
    monkeypatch.setenv("VOIDFABRIC_CACHE", str(tmp_path))
    cfg = RunConfig.from_preset(quick=True, **{"sample.n_particles": 2, "sample.seed": 1,
                                               "numerics.chunk_steps": 500})
    with pytest.raises(PreparationError, match="too small a sample") as exc:
        void_ratio_limits(cfg)
    assert "\n" not in str(exc.value)


def test_unphysical_state_is_an_error(tmp_path, monkeypatch):
    """young = 1e4 Pa at 100 kPa: disks overlap through each other; the void ratio goes
    negative, which must stop the preparation, not "finish" it."""
    monkeypatch.setenv("VOIDFABRIC_CACHE", str(tmp_path))
    cfg = RunConfig.from_preset(quick=True, **{"sample.n_particles": 40, "material.young": 1e4,
                                               "numerics.chunk_steps": 500})
    with pytest.raises(PreparationError, match="unphysical state") as exc:
        void_ratio_limits(cfg)
    assert "\n" not in str(exc.value) and "young" in str(exc.value)


def test_unconverged_search_warns_and_is_recorded(tiny_cfg, tiny_prepared, tmp_path):
    cfg = tiny_cfg.with_overrides(**{"sample.max_search_iterations": 3,
                                     "sample.e_tolerance": 1e-6})
    with pytest.warns(PreparationWarning, match="not converged"):
        p = prepare_sample(cfg)
    assert p.info["search_converged"] is False
    assert len(p.info["warnings"]) == 1 and "not converged" in p.info["warnings"][0]
    assert len(p.info["search_history"]) == 3
    with pytest.warns(PreparationWarning, match="cached sample"):
        assert prepare_sample(cfg).info["cached"]


class _Sample:
    def __init__(self, **kw):
        self.target_dr, self.e_tolerance = 0.5, 0.002
        self.emin_friction, self.emax_friction = 0.0, 1.0
        self.void_ratio = self.e_max = self.e_min = None
        self.__dict__.update(kw)


class _Cfg:
    def __init__(self, **kw):
        self.sample = _Sample(**kw)


LIMITS = {"sim_max": 0.30, "sim_min": 0.20}


def test_target_from_relative_density_stated_limits_or_void_ratio():
    t = prep.target_void_ratio(_Cfg(target_dr=0.4), **LIMITS)
    assert t["e_target"] == pytest.approx(0.30 - 0.4 * 0.10)
    assert (t["target_from"], t["limits_basis"]) == ("dr", "simulated")
    t = prep.target_void_ratio(_Cfg(target_dr=0.5, e_max=0.32, e_min=0.18), **LIMITS)
    assert t["e_target"] == pytest.approx(0.25)
    assert t["target_from"] == "stated_limits" and t["limits_basis"] == "stated"
    assert t["dr_target"] == pytest.approx(0.5)
    t = prep.target_void_ratio(_Cfg(void_ratio=0.22, e_max=0.32, e_min=0.18), **LIMITS)
    assert t["e_target"] == 0.22 and t["target_from"] == "void_ratio"
    assert t["dr_target"] == pytest.approx((0.32 - 0.22) / 0.14)
    with pytest.raises(PreparationError, match=r"sample.void_ratio = 0.4: .* outside"):
        prep.target_void_ratio(_Cfg(void_ratio=0.4), **LIMITS)
    with pytest.raises(PreparationError, match="outside"):
        prep.target_void_ratio(_Cfg(target_dr=0.0, e_max=0.5, e_min=0.2), **LIMITS)


def test_gas_phase_rate_applies_only_without_load():
    st = ServoSettings(pressure=1e5, max_rate=10.0, gas_rate_factor=4.0, gas_stress=0.01)
    assert st.servo(0.0).max_rate == 40.0 and st.servo(999.0).max_rate == 40.0
    assert st.servo(1000.0).max_rate == 10.0 and st.servo(2e5).max_rate == 10.0
    assert st.servo(2e5).gain == 10.0


def test_settings_from_config(tiny_cfg):
    st = ServoSettings.from_config(tiny_cfg)
    assert st.pressure == tiny_cfg.consolidation_stress
    assert st.max_rate == tiny_cfg.prep_strain_rate
    assert st.chunk_steps == tiny_cfg.numerics.chunk_steps
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert st.servo(0.0).target_xx == st.pressure


@pytest.mark.slow
def test_sample_stated_by_its_void_ratio(tiny_cfg, tiny_prepared):
    """sample.void_ratio (config) is the target; the record says so; target_dr is not used."""
    e = tiny_prepared.info["e_min"] + 0.5 * tiny_cfg.sample.e_tolerance  # an end of the bracket
    cfg = tiny_cfg.with_overrides(**{"sample.void_ratio": e, "sample.target_dr": None})
    p = prepare_sample(cfg)
    t = p.info["target"]
    assert t["target_from"] == "void_ratio" and t["e_target"] == e
    assert abs(p.info["e_prepared"] - e) <= cfg.sample.e_tolerance
    assert p.info["e_max"] == tiny_prepared.info["e_max"]  # the same simulated limits
