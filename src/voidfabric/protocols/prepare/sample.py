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
from .limits import void_ratio_limits
from .search import _search
from .stages import _checkpoint_every, _Stages

__all__ = ["Prepared", "prepare_at_density", "to_shearing_material", "to_shearing_timestep"]


@dataclass
class Prepared:
    """A consolidated sample at the target density, ready to shear."""

    state: dict[str, Any]  #: engine state, plain data (bit-exact, for Simulation.from_state)
    info: dict[str, Any] = field(default_factory=dict)  #: preparation record (JSON-able)

    def simulation(self, threads: int | None = None) -> Simulation:
        """A Simulation continuing the prepared state."""
        return Simulation.from_state(self.state, threads=threads)


def _target(cfg: RunConfig, sim_max: float, sim_min: float) -> dict[str, Any]:
    """The target void ratio and how it was stated (see the package docstring, step 4),
    given the simulated limits e_max = ``sim_max`` and e_min = ``sim_min`` (-)."""
    s = cfg.sample
    e_stated = getattr(s, "void_ratio", None)
    emax_stated, emin_stated = getattr(s, "e_max", None), getattr(s, "e_min", None)
    if emax_stated is not None and emin_stated is not None:
        e_max, e_min, basis = float(emax_stated), float(emin_stated), "stated"
    else:
        e_max, e_min, basis = sim_max, sim_min, "simulated"
    if e_stated is not None:
        e_target = float(e_stated)
        how, field_name = "void_ratio", f"sample.void_ratio = {e_stated!r}"
    else:
        e_target = e_max - s.target_dr * (e_max - e_min)
        how = "stated_limits" if basis == "stated" else "dr"
        field_name = f"sample.target_dr = {s.target_dr!r}"
        if basis == "stated":
            field_name += f" with sample.e_max/e_min = {e_max:g}/{e_min:g}"
    lo, hi = sim_min - s.e_tolerance, sim_max + s.e_tolerance
    if not lo <= e_target <= hi:
        raise PreparationError(
            f"{field_name}: target void ratio {e_target:.4f} lies outside the range this "
            f"preparation reaches ({sim_min:.4f} .. {sim_max:.4f}, frictions "
            f"{s.emin_friction:g} .. {s.emax_friction:g})")
    return {"e_target": e_target, "target_from": how, "limits_basis": basis,
            "e_max_used": e_max, "e_min_used": e_min,
            "dr_target": (e_max - e_target) / (e_max - e_min)}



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
    ``sample.e_max``/``e_min`` or to the simulated limits. ``info`` holds e_max, e_min
    (simulated), the target and how it was stated, the friction found and its search history
    (``search_converged``; ``warnings`` lists what fell short), the void ratio and stresses
    after re-equilibration at the shearing friction, the steps of each stage and the cache
    files. ``checkpoint_every`` as in :func:`void_ratio_limits`.
    """
    limits = void_ratio_limits(cfg, progress=progress, check=check, use_cache=use_cache,
                               checkpoint_every=checkpoint_every)
    key = cfg.prepared_key()
    h = _key_hash("prepared", key)
    if use_cache:
        hit = _cache_read("prepared", h)
        if isinstance(hit, dict) and "state" in hit and "info" in hit:
            info = dict(hit["info"], cached=True,
                        cache_file=_cache_file("prepared", h),
                        limits_cached=limits.cached)
            for msg in info.get("warnings") or []:
                warnings.warn(f"{msg} (cached sample)", PreparationWarning, stacklevel=2)
            return Prepared(state=hit["state"], info=_with_state(info, hit["state"], cfg))
    target = _target(cfg, limits.e_max, limits.e_min)
    e_max, e_min, e_target = limits.e_max, limits.e_min, target["e_target"]
    journal = _Journal("prepared", h, _checkpoint_every(cfg, checkpoint_every),
                       cfg.numerics.threads, enabled=use_cache)
    stages = _Stages(cfg, journal, progress, check)
    mu, sim, history, converged = _search(cfg, stages, e_min, e_max, e_target)
    e_prep = void_ratio_of(sim)
    notes: list[str] = []
    if not converged:
        msg = (f"density search: not converged in {cfg.sample.max_search_iterations} "
               f"evaluations; the closest void ratio {e_prep:.4f} is "
               f"{abs(e_prep - e_target):.4f} from the target {e_target:.4f} "
               f"(sample.e_tolerance = {cfg.sample.e_tolerance:g})")
        warnings.warn(msg, PreparationWarning, stacklevel=2)
        notes.append(msg)
    stage = "re-equilibration"
    if stage not in journal.data["done"]:
        saved = journal.resume(stage)
        if saved is None:
            to_shearing_material(sim, cfg)
            saved = (sim, 0)
        sim, eq = stages.run(stage, *saved)
        journal.finish(stage, eq, final=sim.get_state())
    eq = journal.data["done"][stage]
    state = journal.data["final"]
    e_final = eq["void_ratio"]
    e_hi, e_lo = target["e_max_used"], target["e_min_used"]
    done = journal.data["done"]
    info = {
        "e_max": e_max, "e_min": e_min, "e_target": e_target,
        "prep_dt_safety": cfg.prep_dt_safety, "search_shape": cfg.sample.search_shape,
        "target_dr": cfg.sample.target_dr, "target": target,
        "emax_friction": cfg.sample.emax_friction, "emin_friction": cfg.sample.emin_friction,
        "prep_friction": mu, "e_prepared": e_prep, "search_converged": converged,
        "search_history": history, "e_tolerance": cfg.sample.e_tolerance,
        "shear_friction": cfg.material.friction,
        "e_final": e_final,
        "dr_final": (e_hi - e_final) / (e_hi - e_lo),
        "equilibrium": eq,
        "stress_tolerance": cfg.sample.stress_tolerance,
        "unbalanced_tolerance": cfg.sample.unbalanced_tolerance,
        "limits": limits.to_dict(),
        "steps": {"e_max": limits.e_max_compaction.steps,
                  "e_min": limits.e_min_compaction.steps,
                  "density search": [v["steps"] for k, v in done.items()
                                     if k.startswith("density search/")],
                  "re-equilibration": eq["steps"]},
        "warnings": notes,
        "key": key,
    }
    info = _plain(info)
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
