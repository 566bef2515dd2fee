"""The sample at the target density: the density search's closest state, re-equilibrated at the
shearing friction and cached."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

from ...config import RunConfig
from ...dem import Simulation
from .cache import _cache_file, _cache_read, _cache_write, _key_hash
from .consolidation import Check, Progress, void_ratio_of
from .errors import PreparationError, PreparationWarning
from .journal import _Journal, _plain
from .limits import Limits, void_ratio_limits
from .search import _search
from .stages import _checkpoint_every, _Stages

__all__ = ["Prepared", "prepare_at_density", "target_void_ratio", "to_shearing_material",
           "to_shearing_timestep"]


@dataclass
class Prepared:
    """A consolidated sample at the target density, ready to shear."""

    state: dict[str, Any]  #: engine state, plain data (bit-exact, for Simulation.from_state)
    info: dict[str, Any] = field(default_factory=dict)  #: preparation record (JSON-able)

    def simulation(self, threads: int | None = None) -> Simulation:
        """A Simulation continuing the prepared state."""
        return Simulation.from_state(self.state, threads=threads)


def target_void_ratio(cfg: RunConfig, sim_max: float, sim_min: float) -> dict[str, Any]:
    """The target void ratio of the density search (package docstring, step 4) and how it was
    stated, given the simulated limits e_max = ``sim_max`` and e_min = ``sim_min`` (void
    ratios, -).

    The target is ``sample.void_ratio`` when stated, else e_max - Dr (e_max - e_min) with
    Dr = ``sample.target_dr`` and the limits ``sample.e_max``/``e_min`` when both are stated,
    else the simulated ones. Returns ``{"e_target", "target_from", "limits_basis",
    "e_max_used", "e_min_used", "dr_target"}``: the target (-); ``"void_ratio"``,
    ``"stated_limits"`` or ``"dr"``; ``"stated"`` or ``"simulated"``; the limits the relative
    density refers to (-); the target's relative density with respect to them (-). Raises
    :class:`PreparationError`, naming the field, when the target lies outside the simulated
    limits widened by ``sample.e_tolerance`` (no preparation friction reaches it).
    """
    s = cfg.sample
    e_max, e_min, basis = _limits_basis(s, sim_max, sim_min)
    e_stated = getattr(s, "void_ratio", None)
    if e_stated is not None:
        e_target = float(e_stated)
        how, field_name = "void_ratio", f"sample.void_ratio = {e_stated!r}"
    else:
        e_target = e_max - s.target_dr * (e_max - e_min)
        how = "stated_limits" if basis == "stated" else "dr"
        field_name = f"sample.target_dr = {s.target_dr!r}"
        if basis == "stated":
            field_name += f" with sample.e_max/e_min = {e_max:g}/{e_min:g}"
    _check_reachable(s, field_name, e_target, sim_max, sim_min)
    return {"e_target": e_target, "target_from": how, "limits_basis": basis,
            "e_max_used": e_max, "e_min_used": e_min,
            "dr_target": (e_max - e_target) / (e_max - e_min)}


def _limits_basis(s: Any, sim_max: float, sim_min: float) -> tuple[float, float, str]:
    """The limits a relative density refers to (e_max, e_min, -) and their basis: the stated
    ``sample.e_max``/``e_min`` when both are given, else the simulated ones."""
    emax_stated, emin_stated = getattr(s, "e_max", None), getattr(s, "e_min", None)
    if emax_stated is not None and emin_stated is not None:
        return float(emax_stated), float(emin_stated), "stated"
    return sim_max, sim_min, "simulated"


def _check_reachable(s: Any, field_name: str, e_target: float, sim_max: float,
                     sim_min: float) -> None:
    """Refuse a target void ratio outside the simulated limits widened by the tolerance."""
    lo, hi = sim_min - s.e_tolerance, sim_max + s.e_tolerance
    if not lo <= e_target <= hi:
        raise PreparationError(
            f"{field_name}: target void ratio {e_target:.4f} lies outside the range this "
            f"preparation reaches ({sim_min:.4f} .. {sim_max:.4f}, frictions "
            f"{s.emin_friction:g} .. {s.emax_friction:g})")


def to_shearing_timestep(sim: Simulation, cfg: RunConfig, *, floor: bool = True) -> None:
    """Give an automatic timestep the shear's factor ``numerics.dt_safety`` and, with
    ``floor``, its floor ``numerics.dt_floor_overlap`` (re-estimated from the state as it is);
    nothing when it already has them or the timestep is fixed. The preparation's
    re-equilibration takes the factor only: a prepared state (and its cache key) does not
    depend on the shear's floor."""
    num = cfg.numerics
    new_floor = floor and sim.dt_floor_overlap != num.dt_floor_overlap
    if sim.auto_dt and (sim.dt_safety != num.dt_safety or new_floor):
        sim.use_auto_dt(num.dt_safety, num.dt_floor_overlap if floor else None)


def to_shearing_material(sim: Simulation, cfg: RunConfig) -> None:
    """Give a compacted sample the shearing friction and damping and the shear's timestep
    factor (not its floor): the start of the re-equilibration at the consolidation stress."""
    sim.set_friction(cfg.material.friction)
    sim.set_damping(local=cfg.material.local_damping, viscous=cfg.material.viscous_damping)
    to_shearing_timestep(sim, cfg, floor=False)



def prepare_at_density(cfg: RunConfig, *, progress: Progress = None, check: Check = None,
                       use_cache: bool = True, checkpoint_every: float | None = None
                       ) -> Prepared:
    """The consolidated, re-equilibrated sample at the target density (cached); its
    coordination is what the density search gives (``sample.target_Z`` is not looked at:
    :func:`~voidfabric.protocols.prepare.prepare_sample` dispatches on it).

    The target is ``sample.void_ratio``, or ``sample.target_dr`` relative to the stated
    ``sample.e_max``/``e_min`` or to the simulated limits (:func:`target_void_ratio`).
    ``info`` holds e_max, e_min (simulated), the target and how it was stated, the friction
    found and its search history (``search_converged``; ``warnings`` lists what fell short),
    the void ratio and stresses after re-equilibration at the shearing friction, the steps of
    each stage and the cache files. ``checkpoint_every`` as in :func:`void_ratio_limits`.
    """
    limits = void_ratio_limits(cfg, progress=progress, check=check, use_cache=use_cache,
                               checkpoint_every=checkpoint_every)
    key = cfg.prepared_key()
    h = _key_hash("prepared", key)
    if use_cache:
        hit = _cached_sample(cfg, h, limits)
        if hit is not None:
            return hit
    target = target_void_ratio(cfg, limits.e_max, limits.e_min)
    journal = _Journal("prepared", h, _checkpoint_every(cfg, checkpoint_every),
                       cfg.numerics.threads, enabled=use_cache)
    stages = _Stages(cfg, journal, progress, check)
    mu, sim, history, converged = _search(cfg, stages, limits.e_min, limits.e_max,
                                          target["e_target"])
    e_prep = void_ratio_of(sim)
    notes = [] if converged else [_warn_unconverged(cfg, e_prep, target["e_target"])]
    _reequilibrate(cfg, journal, stages, sim)
    found = {"prep_friction": mu, "e_prepared": e_prep, "search_converged": converged,
             "search_history": history}
    info = _record(cfg, key, limits, target, found, journal.data["done"], notes)
    return _store(cfg, h, journal, limits, journal.data["final"], info)


def _cached_sample(cfg: RunConfig, h: str, limits: Limits) -> Prepared | None:
    """The cached sample of key hash ``h``, its recorded warnings issued again (attributed
    to the caller of :func:`prepare_at_density`); None when the cache has none."""
    hit = _cache_read("prepared", h)
    if not (isinstance(hit, dict) and "state" in hit and "info" in hit):
        return None
    info = dict(hit["info"], cached=True, cache_file=_cache_file("prepared", h),
                limits_cached=limits.cached)
    for msg in info.get("warnings") or []:
        warnings.warn(f"{msg} (cached sample)", PreparationWarning, stacklevel=3)
    return Prepared(state=hit["state"], info=_with_state(info, hit["state"], cfg))


def _warn_unconverged(cfg: RunConfig, e_prep: float, e_target: float) -> str:
    """Warn (attributed to the caller of :func:`prepare_at_density`) that the density search
    ended without reaching the tolerance; returns the message for the record."""
    msg = (f"density search: not converged in {cfg.sample.max_search_iterations} "
           f"evaluations; the closest void ratio {e_prep:.4f} is "
           f"{abs(e_prep - e_target):.4f} from the target {e_target:.4f} "
           f"(sample.e_tolerance = {cfg.sample.e_tolerance:g})")
    warnings.warn(msg, PreparationWarning, stacklevel=3)
    return msg


def _reequilibrate(cfg: RunConfig, journal: _Journal, stages: _Stages, sim: Simulation
                   ) -> None:
    """Re-equilibrate the density search's sample ``sim`` at the shearing material (package
    docstring, step 5), continuing saved progress; the journal then holds the stage's record
    under ``done`` and the final state under ``final``."""
    stage = "re-equilibration"
    if stage in journal.data["done"]:
        return
    saved = journal.resume(stage)
    if saved is None:
        to_shearing_material(sim, cfg)
        saved = (sim, 0)
    sim, eq = stages.run(stage, *saved)
    journal.finish(stage, eq, final=sim.get_state())


def _record(cfg: RunConfig, key: dict[str, Any], limits: Limits, target: dict[str, Any],
            found: dict[str, Any], done: dict[str, Any], notes: list[str]) -> dict[str, Any]:
    """The preparation record (JSON-able): the configuration's preparation settings, the
    ``limits``, the ``target`` (:func:`target_void_ratio`), the density search's outcome
    ``found`` ({"prep_friction", "e_prepared", "search_converged", "search_history"}), the
    stages ``done`` and the warnings ``notes``."""
    s = cfg.sample
    eq = done["re-equilibration"]
    e_final = eq["void_ratio"]
    e_hi, e_lo = target["e_max_used"], target["e_min_used"]
    info = {
        "e_max": limits.e_max, "e_min": limits.e_min, "e_target": target["e_target"],
        "prep_dt_safety": cfg.prep_dt_safety, "search_shape": s.search_shape,
        "target_dr": s.target_dr, "target": target,
        "emax_friction": s.emax_friction, "emin_friction": s.emin_friction,
        **found, "e_tolerance": s.e_tolerance,
        "shear_friction": cfg.material.friction,
        "e_final": e_final,
        "dr_final": (e_hi - e_final) / (e_hi - e_lo),
        "equilibrium": eq,
        "stress_tolerance": s.stress_tolerance,
        "unbalanced_tolerance": s.unbalanced_tolerance,
        "limits": limits.to_dict(),
        "limits_particles": limits.key["n_particles"],
        "steps": _steps(limits, done),
        "warnings": notes,
        "key": key,
    }
    return _plain(info)


def _steps(limits: Limits, done: dict[str, Any]) -> dict[str, Any]:
    """The engine steps of each preparation stage: the two limits, every density-search
    evaluation in order, and the re-equilibration."""
    return {"e_max": limits.e_max_compaction.steps,
            "e_min": limits.e_min_compaction.steps,
            "density search": [v["steps"] for k, v in done.items()
                               if k.startswith("density search/")],
            "re-equilibration": done["re-equilibration"]["steps"]}


def _store(cfg: RunConfig, h: str, journal: _Journal, limits: Limits, state: dict[str, Any],
           info: dict[str, Any]) -> Prepared:
    """Write the prepared ``state`` and its record ``info`` to the cache under key hash
    ``h``, remove the progress file, and return the sample."""
    path = _cache_write("prepared", h, {"state": state, "info": info}, info)
    journal.remove()
    info = dict(info, cached=False, cache_file=str(path), limits_cached=limits.cached)
    return Prepared(state=state, info=_with_state(info, state, cfg))


def _with_state(info: dict[str, Any], state: dict[str, Any], cfg: RunConfig
                ) -> dict[str, Any]:
    """``info`` with ``"consolidated"``: the density and fabric of the prepared state
    (:func:`~voidfabric.protocols.sample_state.consolidated_state`), measured on it."""
    from ..sample_state import consolidated_state

    target = info.get("target") or {}
    sim = Simulation.from_state(state, threads=cfg.numerics.threads)
    cs = consolidated_state(sim, target.get("e_max_used", info.get("e_max")),
                            target.get("e_min_used", info.get("e_min")),
                            engine_e_max=info.get("e_max"), engine_e_min=info.get("e_min"))
    return dict(info, consolidated=cs.to_dict())
