"""Sample preparation: consolidation, e_max / e_min, and a sample at a target relative density.

The procedure (all of it deterministic for a given configuration; SI units):

1. **Cloud.** :func:`voidfabric.protocols.cloud.make_cloud` with ``sample.n_particles``,
   ``sample.r_min``/``r_max``, ``sample.cloud_fraction`` and ``sample.seed``.
2. **Consolidation** (:func:`consolidate`): the engine's stress servo on the diagonal of L drives
   sigma_xx and sigma_yy to the consolidation stress p0 (default sigma'_v0 = 100 kPa), with its
   strain rate capped at ``prep_strain_rate`` (default: inertial number 1e-2 at p0, a fast
   compaction; the servo slows down within 10 % of the target stress) and the
   preparation local damping (``sample.prep_local_damping``, 0.3, a numerical device for a
   faster static equilibrium). It ends when |sigma_ii / p0 - 1| < ``stress_tolerance`` (0.5 %)
   for both axes *and* the unbalanced-force ratio is below ``unbalanced_tolerance`` (1e-3),
   both checked every ``numerics.chunk_steps`` steps; then L is set to zero.
3. **e_max / e_min** (:func:`void_ratio_limits`): the cloud consolidated with a very high friction
   ``sample.emax_friction`` (1.0) gives the loosest state e_max; with ``sample.emin_friction``
   (0.0) the densest, e_min. Both are cached per (size distribution, N, seed, material, procedure).
4. **Density search** (:func:`prepare_sample`): the consolidated void ratio e(mu) of the same cloud
   grows with the preparation friction mu from e_min (mu = emin_friction) to e_max
   (mu = emax_friction). The target is e(Dr) = e_max - Dr (e_max - e_min). The search works in
   s = sqrt((mu - mu_min) / (mu_max - mu_min)) (e(mu) is steep at small mu and flat at large, so
   e is closer to linear in s) with the bracket [0, 1] known from step 3, and narrows it by the
   Illinois variant of regula falsi (a secant through the bracket ends, with the retained end's
   residual halved when the same end is kept twice), safeguarded to stay at least 5 % of the
   bracket inside it (else bisection). It stops when |e - e(Dr)| <= ``e_tolerance`` (0.002) or
   after ``max_search_iterations`` evaluations (then the closest is used and the record says
   ``converged: false``).
5. **Shearing material**: friction restored to ``material.friction`` (0.5) and the damping to the
   shearing values; the servo re-equilibrates at p0 with the same two tolerances. The state is
   cached, keyed by every parameter it depends on, and reused by later runs with the same sample.

Cache folder: ``$VOIDFABRIC_CACHE`` if set, else ``$XDG_CACHE_HOME/voidfabric`` or
``~/.cache/voidfabric``. Keys include a hash of the engine's source, so an engine change never
reuses stale samples.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import pickle
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..config import RunConfig
from ..errors import VoidfabricError
from ..snapshot import Snapshot
from . import _engine as eng
from .cloud import make_cloud

__all__ = ["PreparationError", "Prepared", "cache_dir", "consolidate", "void_ratio_limits",
           "prepare_sample", "void_ratio_of"]

PROTOCOL_VERSION = 1
Progress = Callable[[dict[str, Any]], None] | None
Check = Callable[[], None] | None


class PreparationError(VoidfabricError):
    """The preparation could not reach its targets (stress, equilibrium, void ratio)."""


# --------------------------------------------------------------------------------------------
# cache
# --------------------------------------------------------------------------------------------
def cache_dir() -> Path:
    """The cache folder ($VOIDFABRIC_CACHE, else the user's cache dir / voidfabric)."""
    env = os.environ.get("VOIDFABRIC_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "voidfabric"


def _engine_fingerprint() -> str:
    import voidfabric.dem as dem

    h = hashlib.sha256()
    root = Path(dem.__file__).parent
    for f in sorted(root.glob("*.py")):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _key_hash(kind: str, key: dict[str, Any]) -> str:
    from .. import __version__

    full = {"kind": kind, "key": key, "protocol": PROTOCOL_VERSION, "version": __version__,
            "engine": _engine_fingerprint()}
    return hashlib.sha256(json.dumps(full, sort_keys=True).encode()).hexdigest()[:20]


def _cache_read(kind: str, h: str) -> Any | None:
    path = cache_dir() / kind / f"{h}.pkl"
    if not path.exists():
        return None
    try:
        with open(path, "rb") as fh:
            return pickle.load(fh)
    except Exception:  # noqa: BLE001 - a damaged cache entry is recomputed
        return None


def _cache_write(kind: str, h: str, obj: Any, info: dict[str, Any]) -> Path:
    from ..store import atomic_write_bytes, atomic_write_json

    d = cache_dir() / kind
    d.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(d / f"{h}.pkl", pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL))
    atomic_write_json(d / f"{h}.json", info)
    return d / f"{h}.pkl"


# --------------------------------------------------------------------------------------------
# consolidation
# --------------------------------------------------------------------------------------------
def void_ratio_of(sim: Any) -> float:
    """2D void ratio of the simulation's cell (-)."""
    h = np.asarray(sim.H, dtype=float)
    area = abs(float(np.linalg.det(h)))
    solid = float(np.pi * np.sum(np.asarray(sim.radii if hasattr(sim, "radii")
                                            else sim.to_snapshot().radii) ** 2))
    return (area - solid) / solid


def consolidate(sim: Any, cfg: RunConfig, *, label: str = "consolidation",
                max_steps: int = 20_000_000, progress: Progress = None, check: Check = None
                ) -> dict[str, Any]:
    """Servo the simulation to the isotropic consolidation stress and static equilibrium.

    The engine's StressServo on the diagonal of L with rate cap ``prep_strain_rate`` and gain
    ``sample.servo_gain`` (1/s per unit relative stress error; default equal to the rate cap,
    so the full rate applies only far from the target and the approach slows down in
    proportion to the remaining error, without overshoot). It ends when both stresses are
    within ``stress_tolerance`` of the target and the unbalanced-force ratio is below
    ``unbalanced_tolerance``, checked every ``numerics.chunk_steps`` steps; then L = 0.

    Returns {"steps", "sigma_xx", "sigma_yy", "unbalanced_force", "void_ratio", "Z"} (SI).
    Raises PreparationError after ``max_steps`` steps without convergence.
    """
    p0 = cfg.consolidation_stress
    s = cfg.sample
    tol = s.stress_tolerance
    utol = s.unbalanced_tolerance
    gain = s.servo_gain if s.servo_gain is not None else cfg.prep_strain_rate
    servo = eng.make_servo(p0, p0, cfg.prep_strain_rate, gain=gain)
    chunk = cfg.numerics.chunk_steps
    steps = 0
    m = eng.measure(sim)
    while True:
        if check is not None:
            check()
        steps += int(sim.run(chunk, servo=servo))
        m = eng.measure(sim)
        err = max(abs(m.sxx / p0 - 1.0), abs(m.syy / p0 - 1.0))
        if progress is not None:
            progress({"phase": label, "sigma_xx": m.sxx, "sigma_yy": m.syy, "Z": m.Z,
                      "unbalanced": m.unbalanced, "void_ratio": void_ratio_of(sim),
                      "steps": steps})
        if err < tol and m.unbalanced < utol:
            break
        if steps >= max_steps:
            raise PreparationError(
                f"{label}: no equilibrium at {p0 / 1e3:g} kPa after {steps} steps "
                f"(sigma_xx = {m.sxx / 1e3:.3f} kPa, sigma_yy = {m.syy / 1e3:.3f} kPa, "
                f"unbalanced force ratio {m.unbalanced:.2e})"
            )
    sim.L = np.zeros((2, 2))
    return {"steps": steps, "sigma_xx": m.sxx, "sigma_yy": m.syy,
            "unbalanced_force": m.unbalanced, "void_ratio": void_ratio_of(sim), "Z": m.Z}


def _fresh(cfg: RunConfig, cloud: Snapshot, friction: float, local: float) -> Any:
    mat = cfg.material
    material = eng.make_material(mat.young, mat.poisson, mat.density, friction, local,
                                 mat.viscous_damping)
    return eng.make_simulation(cloud, material, cfg.thickness, cfg.numerics.dt,
                               cfg.numerics.dt_safety, cfg.numerics.threads)


def _cloud(cfg: RunConfig) -> Snapshot:
    s = cfg.sample
    return make_cloud(s.n_particles, s.r_min, s.r_max, s.cloud_fraction, s.seed)


def _evaluate(cfg: RunConfig, cloud: Snapshot, friction: float, label: str,
              progress: Progress, check: Check) -> tuple[float, Any, dict[str, Any]]:
    sim = _fresh(cfg, cloud, friction, cfg.sample.prep_local_damping)
    info = consolidate(sim, cfg, label=label, progress=progress, check=check)
    info["friction"] = friction
    return info["void_ratio"], sim, info


# --------------------------------------------------------------------------------------------
# e_max / e_min
# --------------------------------------------------------------------------------------------
def void_ratio_limits(cfg: RunConfig, *, progress: Progress = None, check: Check = None,
                      use_cache: bool = True) -> dict[str, Any]:
    """e_max and e_min of the configuration's sample (cached); see the module docstring.

    Returns {"e_max", "e_min", "emax": info, "emin": info, "cached", "cache_file"}.
    """
    key = cfg.sample_key()
    h = _key_hash("limits", key)
    if use_cache:
        hit = _cache_read("limits", h)
        if hit is not None:
            out = dict(hit)
            out["cached"] = True
            out["cache_file"] = str(cache_dir() / "limits" / f"{h}.pkl")
            return out
    cloud = _cloud(cfg)
    s = cfg.sample
    e_max, _, imax = _evaluate(cfg, cloud, s.emax_friction, "e_max", progress, check)
    e_min, _, imin = _evaluate(cfg, cloud, s.emin_friction, "e_min", progress, check)
    if not e_max > e_min:
        raise PreparationError(
            f"e_max = {e_max:.4f} (friction {s.emax_friction}) is not above e_min = {e_min:.4f}"
            f" (friction {s.emin_friction}); the sample is too small or the procedure failed"
        )
    out = {"e_max": e_max, "e_min": e_min, "emax": imax, "emin": imin, "key": key}
    path = _cache_write("limits", h, out, out)
    out = dict(out)
    out["cached"] = False
    out["cache_file"] = str(path)
    return out


# --------------------------------------------------------------------------------------------
# the sample at a target relative density
# --------------------------------------------------------------------------------------------
@dataclass
class Prepared:
    """A consolidated sample at the target density, ready to shear."""

    state: Any  #: engine state (bit-exact, for Simulation.from_state)
    info: dict[str, Any] = field(default_factory=dict)  #: preparation record (JSON-able)

    def simulation(self, threads: int | None = None) -> Any:
        """A Simulation continuing the prepared state."""
        return eng.restore(self.state, threads)


def _search(cfg: RunConfig, cloud: Snapshot, limits: dict[str, Any], e_target: float,
            progress: Progress, check: Check) -> tuple[float, Any, list[dict[str, Any]], bool]:
    s = cfg.sample
    mu_lo, mu_hi = s.emin_friction, s.emax_friction
    tol = s.e_tolerance
    history: list[dict[str, Any]] = [
        {"friction": mu_lo, "void_ratio": limits["e_min"], "s": 0.0},
        {"friction": mu_hi, "void_ratio": limits["e_max"], "s": 1.0},
    ]

    def mu_of(x: float) -> float:
        return mu_lo + (mu_hi - mu_lo) * x * x

    # ends of the bracket: already known from the limits
    a, fa = 0.0, limits["e_min"] - e_target
    b, fb = 1.0, limits["e_max"] - e_target
    if abs(fa) <= tol or abs(fb) <= tol:
        x = 0.0 if abs(fa) <= abs(fb) else 1.0
        e, sim, _ = _evaluate(cfg, cloud, mu_of(x), "density search", progress, check)
        return mu_of(x), sim, history, True
    best: tuple[float, float, Any] | None = None  # (|f|, mu, sim)
    kept = 0  # +1 when a was kept last, -1 when b
    for _ in range(s.max_search_iterations - 2):
        x = b - fb * (b - a) / (fb - fa)
        lo, hi = a + 0.05 * (b - a), b - 0.05 * (b - a)
        if not lo <= x <= hi or not math.isfinite(x):
            x = 0.5 * (a + b)
        mu = mu_of(x)
        e, sim, _ = _evaluate(cfg, cloud, mu, "density search", progress, check)
        f = e - e_target
        history.append({"friction": mu, "void_ratio": e, "s": x})
        if best is None or abs(f) < best[0]:
            best = (abs(f), mu, sim)
        if abs(f) <= tol:
            return mu, sim, history, True
        if f < 0:
            a, fa = x, f
            if kept == +1:
                fb *= 0.5
            kept = +1
        else:
            b, fb = x, f
            if kept == -1:
                fa *= 0.5
            kept = -1
    assert best is not None
    return best[1], best[2], history, False


def prepare_sample(cfg: RunConfig, *, progress: Progress = None, check: Check = None,
                   use_cache: bool = True) -> Prepared:
    """The consolidated, re-equilibrated sample at ``sample.target_dr`` (cached).

    ``info`` holds e_max, e_min, e_target, the friction found and its search history, the void
    ratio and stresses after re-equilibration at the shearing friction, and the cache files.
    """
    limits = void_ratio_limits(cfg, progress=progress, check=check, use_cache=use_cache)
    key = cfg.prepared_key()
    h = _key_hash("prepared", key)
    if use_cache:
        hit = _cache_read("prepared", h)
        if isinstance(hit, Prepared):
            hit.info = dict(hit.info, cached=True,
                            cache_file=str(cache_dir() / "prepared" / f"{h}.pkl"))
            hit.info["limits_cached"] = limits["cached"]
            return hit
    e_max, e_min = limits["e_max"], limits["e_min"]
    dr = cfg.sample.target_dr
    e_target = e_max - dr * (e_max - e_min)
    cloud = _cloud(cfg)
    mu, sim, history, converged = _search(cfg, cloud, limits, e_target, progress, check)
    e_prep = void_ratio_of(sim)
    # shearing material, re-equilibration
    sim.set_friction(cfg.material.friction)
    eng.set_damping(sim, cfg.material.local_damping, cfg.material.viscous_damping)
    eq = consolidate(sim, cfg, label="re-equilibration", progress=progress, check=check)
    e_final = eq["void_ratio"]
    info = {
        "e_max": e_max, "e_min": e_min, "e_target": e_target, "target_dr": dr,
        "emax_friction": cfg.sample.emax_friction, "emin_friction": cfg.sample.emin_friction,
        "prep_friction": mu, "e_prepared": e_prep, "search_converged": converged,
        "search_history": history, "e_tolerance": cfg.sample.e_tolerance,
        "shear_friction": cfg.material.friction,
        "e_final": e_final,
        "dr_final": (e_max - e_final) / (e_max - e_min),
        "equilibrium": eq,
        "stress_tolerance": cfg.sample.stress_tolerance,
        "unbalanced_tolerance": cfg.sample.unbalanced_tolerance,
        "limits": {k: v for k, v in limits.items() if k not in ("key",)},
        "key": key,
    }
    prepared = Prepared(state=eng.state_of(sim), info=info)
    path = _cache_write("prepared", h, prepared, info)
    prepared.info = dict(info, cached=False, cache_file=str(path),
                         limits_cached=limits["cached"])
    return prepared
