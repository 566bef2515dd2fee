"""The sample a configuration asks for: at its target density alone
(:func:`~voidfabric.protocols.prepare.sample.prepare_at_density`), or at its target density and
coordination number ``sample.target_Z``
(:func:`~voidfabric.protocols.prepare.targets.prepare_to_targets`)."""

from __future__ import annotations

from ...config import RunConfig
from .consolidation import Check, Progress
from .sample import Prepared, prepare_at_density
from .targets import prepare_to_targets

__all__ = ["prepare_sample"]


def prepare_sample(cfg: RunConfig, *, progress: Progress = None, check: Check = None,
                   use_cache: bool = True, checkpoint_every: float | None = None) -> Prepared:
    """The consolidated, re-equilibrated sample of ``cfg`` (cached).

    The target is ``sample.void_ratio``, or ``sample.target_dr`` relative to the stated
    ``sample.e_max``/``e_min`` or to the simulated limits; with ``sample.target_Z`` the
    coordination number is a second target, reached by preconsolidation. ``info`` holds
    e_max, e_min (simulated), the target and how it was stated, the friction found and its
    search history (``search_converged``; ``warnings`` lists what fell short), the void ratio
    and stresses after re-equilibration at the shearing friction, the steps of each stage, the
    cache files and, with ``target_Z``, the preconsolidation search
    (``fabric_search``). ``checkpoint_every``: wall-clock seconds between saves of the
    progress inside a stage (default ``cfg.checkpoint_every``).
    """
    kw = {"progress": progress, "check": check, "use_cache": use_cache,
          "checkpoint_every": checkpoint_every}
    if cfg.sample.target_Z is not None:
        return prepare_to_targets(cfg, **kw)
    return prepare_at_density(cfg, **kw)
