"""The preparation schedule: its own timestep factor and the model-guided density search.

The search is exercised on synthetic e(friction) curves (no simulation): a fake compaction
returns the curve's void ratio, so the number of evaluations and the bracket are exact.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from voidfabric.config import RunConfig
from voidfabric.dem import Simulation
from voidfabric.protocols import prepare as prep
from voidfabric.protocols.prepare import prepare_sample, void_ratio_limits

E_MIN, E_MAX = 0.18, 0.255


# ---- the shape model ------------------------------------------------------------------------
@pytest.mark.parametrize("c", [0.05, 0.22, 1.0, 20.0])
def test_shape_curve_runs_from_corner_to_corner_rising_and_concave(c):
    x = np.linspace(0.0, 1.0, 201)
    y = prep.shape_curve(x, c)
    assert y[0] == 0.0 and y[-1] == pytest.approx(1.0, abs=1e-15)
    assert np.all(np.diff(y) > 0)
    assert np.all(np.diff(y, 2) < 0)  # steep at small friction, flat at large
    assert np.all(y >= x)  # above the straight line: e(mu) rises fastest at small mu


@pytest.mark.parametrize("c", [0.05, 0.22, 1.0])
def test_shape_inverse_inverts(c):
    for x in np.linspace(0.0, 1.0, 11):
        assert prep.shape_inverse(float(prep.shape_curve(x, c)), c) == pytest.approx(x, abs=1e-12)


@pytest.mark.parametrize("c", [0.02, 0.3, 5.0])
def test_fit_recovers_the_shape_of_exact_points(c):
    pts = [(x, float(prep.shape_curve(x, c))) for x in (0.05, 0.1, 0.4)]
    assert prep.fit_shape(pts, prior=0.22) == pytest.approx(c, rel=1e-6)


def test_fit_of_one_point_passes_through_it_and_no_point_gives_the_prior():
    c = prep.fit_shape([(0.09, 0.37)], prior=0.5)
    assert prep.shape_curve(0.09, c) == pytest.approx(0.37, abs=1e-9)
    # independently: the hyperbola through (x, y) has c = x (1 - y) / (y - x)
    assert c == pytest.approx(0.09 * 0.63 / 0.28, rel=1e-6)
    assert prep.fit_shape([], prior=0.5) == 0.5


# ---- the search on synthetic curves ---------------------------------------------------------
class _FakeSim:
    def get_state(self) -> dict:
        return {"fake": np.zeros(1)}


def _search(monkeypatch, curve, target_dr, shape, tol=0.002, iterations=14):
    """Run the density search on ``curve(mu) -> e``; returns (mu, history, converged)."""
    monkeypatch.setattr(Simulation, "from_state",
                        staticmethod(lambda state, threads=None: _FakeSim()))
    cfg = RunConfig.from_preset(**{"sample.search_shape": shape, "sample.target_dr": target_dr,
                                   "sample.e_tolerance": tol,
                                   "sample.max_search_iterations": iterations})
    journal = prep._Journal("prepared", "synthetic", None, None, enabled=False)
    calls = []

    class Stages:
        def __init__(self):
            self.journal = journal

        def compaction(self, stage, mu):
            calls.append(mu)
            return _FakeSim(), {"void_ratio": float(curve(mu)), "steps": 1}

    e_min, e_max = float(curve(0.0)), float(curve(1.0))
    e_t = e_max - target_dr * (e_max - e_min)
    mu, _, history, converged = prep._search(cfg, Stages(), e_min, e_max, e_t)
    assert len(calls) == len(history) - 2
    return mu, history, converged, e_t


def _tanh_curve(scale):
    """A rising, saturating e(mu) of another family than the model's (independent check)."""
    return lambda mu: E_MIN + (E_MAX - E_MIN) * math.tanh(mu / scale) / math.tanh(1.0 / scale)


@pytest.mark.parametrize("dr", [0.46, 0.62, 0.74])
@pytest.mark.parametrize("scale", [0.15, 0.3])
def test_model_search_converges_within_tolerance_inside_the_bracket(monkeypatch, dr, scale):
    curve = _tanh_curve(scale)
    mu, history, converged, e_t = _search(monkeypatch, curve, dr, 0.22)
    assert converged
    assert abs(curve(mu) - e_t) <= 0.002
    assert all(0.0 <= h["friction"] <= 1.0 for h in history)


def test_model_search_needs_fewer_evaluations_than_the_secant(monkeypatch):
    """Over curves of the study's range of shapes and the three Dr, the model-guided search
    evaluates fewer frictions in all than the secant in sqrt(mu) (one more at worst in a
    single case, where the secant's first guess happens to land)."""
    model, secant = 0, 0
    for c in (0.15, 0.2, 0.25, 0.3):
        for dr in (0.46, 0.62, 0.74):

            def curve(mu, c=c):
                return E_MIN + (E_MAX - E_MIN) * prep.shape_curve(mu, c)

            _, h_model, ok_model, _ = _search(monkeypatch, curve, dr, 0.22)
            _, h_secant, ok_secant, _ = _search(monkeypatch, curve, dr, "auto")
            assert ok_model and ok_secant
            assert len(h_model) <= len(h_secant) + 1, (c, dr)
            model += len(h_model) - 2
            secant += len(h_secant) - 2
    assert model < 0.8 * secant, (model, secant)


def test_model_search_on_a_noisy_curve_keeps_a_bracket_and_ends(monkeypatch):
    """A curve with a rough, non-monotone part near the target (as small samples give):
    the search still ends, inside [mu_min, mu_max], with the closest evaluation reported."""
    rng = np.random.default_rng(3)
    bumps = rng.normal(0.0, 0.004, 64)

    def curve(mu):
        base = E_MIN + (E_MAX - E_MIN) * prep.shape_curve(mu, 0.25)
        return base + (0.0 if mu in (0.0, 1.0) else bumps[int(mu * 63.999)])

    mu, history, converged, e_t = _search(monkeypatch, curve, 0.62, 0.22, iterations=8)
    assert len(history) - 2 <= 8 - 2
    errors = [abs(h["void_ratio"] - e_t) for h in history[2:]]
    assert abs(curve(mu) - e_t) == pytest.approx(min(errors))
    assert all(0.0 <= h["friction"] <= 1.0 for h in history)
    if converged:
        assert min(errors) <= 0.002


# ---- configuration and cache keys -----------------------------------------------------------
def test_preparation_timestep_factor_and_its_key():
    cfg = RunConfig.from_preset()
    assert cfg.prep_dt_safety == cfg.sample.prep_dt_safety
    assert cfg.sample_key()["prep_dt_safety"] == cfg.sample.prep_dt_safety
    assert "search_shape" not in cfg.sample_key()  # the limits do not depend on the search
    assert cfg.prepared_key()["search_shape"] == cfg.sample.search_shape
    old = RunConfig.from_preset(**{"sample.prep_dt_safety": "auto",
                                   "sample.search_shape": "auto",
                                   "numerics.dt_safety": 0.45})
    assert old.prep_dt_safety == 0.45  # auto: the shearing factor, as before
    # the schedule before has the keys of before (its cached samples stay valid)
    assert "prep_dt_safety" not in old.sample_key()
    assert "search_shape" not in old.prepared_key()
    assert cfg.sample_key() != old.sample_key()


def test_compactions_run_at_the_preparation_factor(tiny_cfg):
    """A compaction's timestep factor is sample.prep_dt_safety, whatever the shear uses;
    with "auto" it is numerics.dt_safety (the schedule before)."""
    cfg = tiny_cfg.with_overrides(**{"numerics.dt_safety": 0.3, "sample.prep_dt_safety": 0.6})
    s = cfg.sample
    sim0 = prep._fresh(cfg, prep._cloud(cfg), s.emax_friction, s.prep_local_damping)
    assert sim0.auto_dt and sim0.dt_safety == cfg.prep_dt_safety == 0.6
    old = cfg.with_overrides(**{"sample.prep_dt_safety": "auto"})
    sim1 = prep._fresh(old, prep._cloud(old), s.emax_friction, s.prep_local_damping)
    assert sim1.dt_safety == old.prep_dt_safety == 0.3  # the schedule before
    assert sim1.dt == pytest.approx(sim0.dt * 0.3 / 0.6)


def test_prepared_sample_hands_over_at_the_shearing_timestep_factor(tiny_cfg, tmp_path,
                                                                    monkeypatch):
    """Compactions at 0.6, shear at 0.3: the re-equilibration and the prepared state (the
    shear's start) are at 0.3, re-equilibrated at p0; the record names the factor."""
    monkeypatch.setenv("VOIDFABRIC_CACHE", str(tmp_path))
    cfg = tiny_cfg.with_overrides(**{"numerics.dt_safety": 0.3, "sample.prep_dt_safety": 0.6})
    p = prepare_sample(cfg)
    assert p.info["prep_dt_safety"] == 0.6
    sim = p.simulation()
    assert sim.auto_dt and sim.dt_safety == 0.3
    assert sim.dt == pytest.approx(0.3 * sim.critical_timestep(), rel=0.2)
    eq = p.info["equilibrium"]
    p0 = cfg.consolidation_stress
    assert abs(eq["sigma_xx"] / p0 - 1) < cfg.sample.stress_tolerance
    assert eq["unbalanced_force"] < cfg.sample.unbalanced_tolerance


def test_limits_at_the_preparation_factor_are_deterministic_and_in_equilibrium(tiny_cfg,
                                                                              tiny_prepared):
    """Recomputed without the cache, e_max and e_min are those of the cached preparation bit
    for bit; both compactions ended at p0 within tolerance and in equilibrium, and the
    prepared void ratio lies between them."""
    again = void_ratio_limits(tiny_cfg, use_cache=False)
    ref = tiny_prepared.info
    assert (again.e_max, again.e_min) == (ref["e_max"], ref["e_min"])
    assert again.e_max_compaction.steps == ref["steps"]["e_max"]
    assert again.e_min_compaction.steps == ref["steps"]["e_min"]
    assert again.to_dict() == dict(ref["limits"], cached=False, cache_file=again.cache_file)
    p0, s = tiny_cfg.consolidation_stress, tiny_cfg.sample
    for stage in ("e_max", "e_min"):
        info = again.compaction(stage)
        assert abs(info.sigma_xx / p0 - 1) < s.stress_tolerance
        assert abs(info.sigma_yy / p0 - 1) < s.stress_tolerance
        assert info.unbalanced_force < s.unbalanced_tolerance
        assert info.friction == getattr(s, stage.replace("_", "") + "_friction")
    assert ref["e_max"] > ref["e_final"] > ref["e_min"]
    assert ref["e_max"] > ref["e_target"] > ref["e_min"]


def test_search_state_brackets_an_analytic_root_and_round_trips():
    """Illinois steps on f(s) = s^3 - 0.2 (root 0.2 ** (1/3)): the bracket always holds the
    root and narrows, the search converges to it, and every state survives its dict form."""
    from voidfabric.protocols.prepare.search import SearchState, _next_point

    root = 0.2 ** (1.0 / 3.0)
    # the "void ratio" is f + target with target 0: limits e(0) = -0.2, e(1) = 0.8
    st = SearchState.start(-0.2, 0.8, 0.0, 0.0, 1.0, tol=1e-10)
    assert st.end is None and st.history[0]["s"] == 0.0 and st.history[1]["s"] == 1.0
    widths = [st.b - st.a]
    for _ in range(60):
        x = _next_point(st)
        f = x ** 3 - 0.2
        st = st.evaluated(x, x * x, f, f, tol=1e-10)
        assert SearchState.from_dict(st.to_dict()) == st
        if st.finished:
            break
        assert st.a <= root <= st.b and st.fa < 0.0 < st.fb
        widths.append(st.b - st.a)
    assert st.converged and abs(st.best_friction - root ** 2) < 1e-8
    assert len(widths) > 3 and all(np.diff(widths) <= 0.0)
    # an end already at the target: that end is the only point, and converges at once
    end = SearchState.start(0.0, 1.0, 1e-12, 0.0, 1.0, tol=1e-9)
    assert end.end == 0.0 and "end" in end.to_dict()
    done = end.evaluated(0.0, 0.0, 0.0, -1e-12, tol=1e-9)
    assert done.converged and done.finished and len(done.history) == 2
