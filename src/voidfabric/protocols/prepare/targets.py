"""A sample at a target void ratio and a target coordination number.

The friction search of :func:`~voidfabric.protocols.prepare.sample.prepare_at_density` sets
the void ratio e of the consolidated sample with the compaction friction; on its own it leaves the
coordination number Z to follow: normally consolidated samples of one cloud lie on one curve
Z(e), Z falling as the friction rises and the packing loosens (the compaction rate moves a
sample along that curve, not off it). A second control moves Z off it: overconsolidation.
The density search's compactions go first to a multiple OCR of the consolidation stress
(``sample.preconsolidation_ratio``), then back to it. Loading rearranges the packing and closes
contacts at the higher stress; unloading leaves the rearranged, slightly denser structure but
opens the contacts whose small overlaps came from the higher stress, so that at the same e the
sample has fewer contacts: Z(e) falls with OCR. This is the route to dense packings of low
coordination that the DEM literature describes (Agnolin and Roux 2007, for frictional
spheres: density and coordination set apart by the preparation's history), here for disks.
No preparation of this family raises Z above the normally consolidated curve: a target there
is refused, and the normally consolidated sample is the nearest reachable state.
:func:`reachable_states` maps the region (e, Z) for a set of frictions and ratios.

:func:`prepare_to_targets` searches log10 OCR in [0, 2] (by the secant method from OCR = 1,
where Z is largest) with the friction search inside each evaluation, until |Z - target_Z| <=
``sample.Z_tolerance`` with e within ``sample.e_tolerance``. Every evaluation is an ordinary
prepared sample with its own cache entry and progress file, so the search resumes where it
stopped and gives the same sample bit for bit. When the target cannot be reached within
``sample.max_Z_iterations`` ratios, it raises :class:`PreparationError` naming the nearest
reachable state.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from typing import Any

from ...config import RunConfig
from .consolidation import Check, Progress, ServoSettings, _cloud, _fresh, consolidate
from .errors import PreparationError
from .sample import Prepared, prepare_at_density, to_shearing_material

__all__ = ["OCREvaluation", "ZSearch", "prepare_to_targets", "reachable_states", "search_ratio"]

#: the preconsolidation ratios searched lie in [10^LOG_RANGE[0], 10^LOG_RANGE[1]]
LOG_RANGE = (0.0, 2.0)
#: the first step of the search from OCR = 1 in log10 OCR (to OCR = 10)
FIRST_STEP = 1.0


@dataclass(frozen=True)
class OCREvaluation:
    """One evaluation of the search: the preconsolidation ratio, the sample's e, Z and whether
    its friction search converged on e."""

    ocr: float
    e: float
    Z: float
    e_converged: bool
    friction: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict."""
        return asdict(self)


def _inner(cfg: RunConfig, ocr: float | None) -> RunConfig:
    return cfg.with_overrides(**{"sample.target_Z": "auto",
                                 "sample.preconsolidation_ratio": "auto" if ocr is None
                                 else ocr})


def _evaluate(cfg: RunConfig, x: float, **kw: Any) -> tuple[OCREvaluation, Prepared]:
    r = 10.0 ** x
    p = prepare_at_density(_inner(cfg, None if x == 0.0 else r), **kw)
    cs = p.info["consolidated"]
    return OCREvaluation(r, float(cs["e"]), float(cs["Z"]), bool(p.info["search_converged"]),
                          float(p.info["prep_friction"])), p


@dataclass(frozen=True)
class ZSearch:
    """The outcome of :func:`search_ratio`: the best log10 OCR, its evaluation, whether it is
    within tolerance, and every evaluation in the order made."""

    x: float
    best: OCREvaluation
    reached: bool
    evaluations: tuple[OCREvaluation, ...]


def search_ratio(evaluate: Callable[[float], OCREvaluation], target: float, tol: float,
                 max_evaluations: int) -> ZSearch:
    """Find log10 OCR in :data:`LOG_RANGE` whose sample has |Z - target| <= tol (pure: the
    samples come from ``evaluate(x)``, called at most once per x).

    Z falls with OCR at a fixed e, so the search starts at x = 0 (the largest Z); a target above
    it is out of reach at once. Otherwise it steps to x = :data:`FIRST_STEP` and goes on by the
    secant through the last two evaluations, clamped to the range (a slope of the wrong sign,
    from noise, is passed by a half step further on); it stops at the first evaluation within
    tolerance with a converged e, at ``max_evaluations``, or when the next x was evaluated
    already. The best evaluation is the one nearest the target among those whose e converged.
    """
    lo, hi = LOG_RANGE
    tried: list[tuple[float, OCREvaluation]] = []

    def run(x: float) -> OCREvaluation | None:
        x = min(max(x, lo), hi)
        if any(abs(x - xx) < 1e-9 for xx, _ in tried):
            return None
        ev = evaluate(x)
        tried.append((x, ev))
        return ev

    def good(ev: OCREvaluation) -> bool:
        return ev.e_converged and abs(ev.Z - target) <= tol

    ev = run(0.0)
    if ev is not None and not good(ev) and ev.Z > target:
        ev = run(FIRST_STEP)
        while ev is not None and not good(ev) and len(tried) < max_evaluations:
            (xa, a), (xb, b) = sorted(tried[-2:], key=lambda t: t[0])
            if b.Z != a.Z and (b.Z - a.Z) * (xb - xa) < 0:
                x = xb + (target - b.Z) * (xb - xa) / (b.Z - a.Z)
            else:
                x = tried[-1][0] + 0.5
            ev = run(x)
    pool = [t for t in tried if t[1].e_converged] or tried
    bx, best = min(pool, key=lambda t: abs(t[1].Z - target))
    return ZSearch(bx, best, good(best), tuple(t[1] for t in tried))


def prepare_to_targets(cfg: RunConfig, *, progress: Progress = None, check: Check = None,
                       use_cache: bool = True, checkpoint_every: float | None = None
                       ) -> Prepared:
    """The consolidated sample at the configuration's target e (or Dr) and ``sample.target_Z``
    (see the module docstring). ``info["fabric_search"]`` records every evaluation."""
    s = cfg.sample
    target, tol = s.target_Z, s.Z_tolerance
    kw = {"progress": progress, "check": check, "use_cache": use_cache,
          "checkpoint_every": checkpoint_every}
    if target is None:
        return prepare_at_density(cfg, **kw)
    samples: dict[float, Prepared] = {}

    def evaluate(x: float) -> OCREvaluation:
        ev, p = _evaluate(cfg, x, **kw)
        samples[x] = p
        return ev

    res = search_ratio(evaluate, target, tol, s.max_Z_iterations)
    bev, bp = res.best, samples[res.x]
    if not res.reached:
        zs = [e.Z for e in res.evaluations]
        why = ("above the normally consolidated sample's: no preconsolidation raises Z"
               if target > max(zs) else
               f"below what ratios up to {10 ** LOG_RANGE[1]:g} reach" if target < min(zs)
               else f"not met within {s.max_Z_iterations} ratios")
        raise PreparationError(
            f"sample.target_Z = {target:g}: not reached within {tol:g} at e = "
            f"{bp.info['e_target']:.4f}: {why} (preconsolidation ratios "
            f"{min(e.ocr for e in res.evaluations):.3g}.."
            f"{max(e.ocr for e in res.evaluations):.3g} give Z {min(zs):.3f}..{max(zs):.3f}); "
            f"the nearest reachable state is e = {bev.e:.4f}, Z = {bev.Z:.3f} "
            f"(sample.preconsolidation_ratio = {bev.ocr:.3g})")
    info = dict(bp.info, fabric_search={"target_Z": target, "Z_tolerance": tol,
                                        "preconsolidation_ratio": bev.ocr,
                                        "evaluations": [e.to_dict() for e in
                                                        res.evaluations]})
    return Prepared(state=bp.state, info=info)


def reachable_states(cfg: RunConfig, frictions: list[float], ratios: list[float], *,
                     progress: Progress = None) -> list[dict[str, Any]]:
    """The (e, Z) that one compaction of the configuration's cloud reaches (to OCR times the
    consolidation stress, then back), re-equilibrated at the shearing friction and damping,
    for every compaction friction and preconsolidation ratio: one dict per pair
    (``friction``, ``ocr``, ``e``, ``Z``, ``Z_no_rattlers``, ``steps``). The map of the region
    the two-target preparation can reach."""
    base = ServoSettings.from_config(cfg)
    cloud = _cloud(cfg)
    out = []
    for ocr in ratios:
        loaded = replace(base, pressure=base.pressure * ocr)
        for mu in frictions:
            sim = _fresh(cfg, cloud, mu, cfg.sample.prep_local_damping)
            steps = consolidate(sim, loaded, label="compaction", progress=progress)["steps"]
            if ocr != 1.0:
                steps += consolidate(sim, base, label="unloading", progress=progress)["steps"]
            to_shearing_material(sim, cfg)
            eq = consolidate(sim, base, label="re-equilibration", progress=progress)
            m = sim.measure()
            out.append({"friction": float(mu), "ocr": float(ocr),
                        "e": float(eq["void_ratio"]), "Z": float(m.Z),
                        "Z_no_rattlers": float(m.Z_no_rattlers),
                        "steps": int(steps + eq["steps"])})
    return out

