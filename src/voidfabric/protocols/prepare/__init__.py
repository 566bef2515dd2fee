"""Sample preparation: consolidation, e_max / e_min, and a sample at a target density.

The procedure (all of it deterministic for a given configuration; SI units):

1. **Cloud.** :func:`voidfabric.protocols.cloud.make_cloud` with ``sample.n_particles``,
   ``sample.r_min``/``r_max``, ``sample.cloud_fraction`` and ``sample.seed``.
2. **Consolidation** (:func:`consolidate`, the one servo loop of the package): the engine's
   stress servo on the diagonal of L drives sigma_xx and sigma_yy to the consolidation stress p0
   (default sigma'_v0 = 100 kPa), with its strain rate capped at ``prep_strain_rate`` (default:
   inertial number 1e-2 at p0) and the preparation local damping (``sample.prep_local_damping``,
   0.3, a numerical device for a faster static equilibrium). ``ServoSettings.gas_rate_factor``
   can raise the cap while the cloud carries no load (mean stress below 1 % of p0); it is 1
   (off) by default: a faster schedule has not yet been shown to reach the same e_max/e_min.
   It ends when |sigma_ii / p0 - 1| < ``stress_tolerance`` (0.5 %) for both axes *and* the
   unbalanced-force ratio is below ``unbalanced_tolerance`` (1e-3), both checked every
   ``numerics.chunk_steps`` steps; then L is set to zero. A negative or non-finite void ratio
   or stress stops it with :class:`PreparationError` (an unphysical state: contacts overlapping
   beyond the range of the Hertz law, for instance a far too small ``material.young``).
3. **e_max / e_min** (:func:`void_ratio_limits`): the cloud consolidated with a very high friction
   ``sample.emax_friction`` (1.0) gives the loosest state e_max; with ``sample.emin_friction``
   (0.0) the densest, e_min. Both are cached per (size distribution, N, seed, material, procedure).
   The two compactions are independent: with the automatic thread count on two CPUs or more
   they run at the same time, one engine thread each (:data:`CONCURRENT_LIMITS`), the same bits
   as one after the other.
   A sample whose e_max - e_min is below ``MIN_RANGE_TOLERANCES`` x ``e_tolerance`` cannot
   resolve a relative density and is refused (too few particles).
   **Timestep of the compactions** (steps 3 and 4): ``sample.prep_dt_safety`` (0.6) x the
   critical estimate when the timestep is automatic, whatever the shear uses
   (``numerics.dt_safety``); ``"auto"`` takes ``numerics.dt_safety``, the shear's factor.
   docs/explanation/validation.md gives the measurements behind the factor (0.9 makes
   e_max and e_min scatter several times more from seed to seed; 0.6 does not).
4. **Density search** (:func:`prepare_sample`): the target void ratio is ``sample.void_ratio``
   when stated, else e_max - Dr (e_max - e_min) with the stated ``sample.e_max``/``e_min`` when
   given, else with the simulated limits of step 3. The consolidated void ratio e(mu) of the same
   cloud grows with the preparation friction mu from e_min (mu = emin_friction) to e_max
   (mu = emax_friction); a target outside that range is refused. The search works in
   s = sqrt((mu - mu_min) / (mu_max - mu_min)) (e(mu) is steep at small mu and flat at large, so
   e is closer to linear in s) with the bracket [0, 1] known from step 3. Each evaluation is
   placed by a model of the curve, y = x (1 + c) / (x + c) with x = (mu - mu_min) /
   (mu_max - mu_min) and y = (e - e_min) / (e_max - e_min) (:func:`shape_curve`): c is
   ``sample.search_shape`` (0.22, fitted to the study's earlier searches) before the first
   evaluation, then the least-squares fit to the evaluations so far (:func:`fit_shape`), and
   the point is the model's friction at the target. A point closer than 5 % of the bracket to
   its ends (or outside it) is replaced by the model-free search (``search_shape = "auto"``
   uses it throughout): the
   Illinois variant of regula falsi (a secant through the bracket ends, with the retained
   end's residual halved when the same end is kept twice), safeguarded the same way (else
   bisection). Every evaluation narrows the bracket. It stops when |e - e_target| <=
   ``e_tolerance`` (0.002)
   or after ``max_search_iterations`` evaluations: then the closest is used, the record says
   ``search_converged: false`` and a :class:`PreparationWarning` is issued.
5. **Shearing material**: friction restored to ``material.friction`` (0.5), the damping to the
   shearing values and the timestep factor to ``numerics.dt_safety``; the servo re-equilibrates
   at p0 with the same two tolerances. The state is
   cached, keyed by every parameter it depends on, and reused by later runs with the same sample.

**Progress inside the stages.** Every ``checkpoint_every`` wall-clock seconds (the run's
``--checkpoint-every``), at the end of every stage, and when a callback (``check``,
``progress``) raises, the progress is saved in the cache folder as a versioned data file
(``<kind>/<key>.partial``: the engine state of the stage under way, its step count, the finished
stages and the search's bracket; the two limits compactions keep one file each,
``limits/<key>-e_max.partial`` and ``-e_min``, because they may run at the same time). A later
preparation of the same sample continues from there and ends in the same state bit for bit,
because every decision is taken at chunk boundaries from the simulation state alone, never
from the wall clock.

Cache folder: ``$VOIDFABRIC_CACHE`` if set, else ``$XDG_CACHE_HOME/voidfabric`` or
``~/.cache/voidfabric``. Keys include a hash of the engine's source, so an engine change never
reuses stale samples.

The package's modules, one job each: :mod:`.consolidation` (the servo loop, the cloud and the
fresh simulation), :mod:`.stages` (the consolidations of one product, continuing saved
progress), :mod:`.journal` (the progress files), :mod:`.cache` (cache keys and entries),
:mod:`.limits` (e_max and e_min), :mod:`.search` (the density search), :mod:`.sample` (the
sample at the target density), :mod:`.targets` (the sample at a target density and
coordination number, by preconsolidation) and :mod:`.entry` (:func:`prepare_sample`, which of
the two a configuration asks for).
"""

from __future__ import annotations

from .cache import PROTOCOL_VERSION, cache_dir
from .consolidation import (
    GAS_RATE_FACTOR,
    GAS_STRESS,
    Check,
    Progress,
    ServoSettings,
    consolidate,
    void_ratio_of,
)
from .entry import prepare_sample
from .errors import PreparationError, PreparationWarning
from .journal import PARTIAL_KIND, PARTIAL_VERSION
from .limits import (
    LIMIT_STAGES,
    MIN_RANGE_TOLERANCES,
    CompactionResult,
    Limits,
    LimitStage,
    check_limits_range,
    void_ratio_limits,
)
from .sample import (
    Prepared,
    prepare_at_density,
    target_void_ratio,
    to_shearing_material,
    to_shearing_timestep,
)
from .search import SHAPE_RANGE, fit_shape, shape_curve, shape_inverse
from .targets import prepare_to_targets, reachable_states

# isort: split
# private names used by tests
from .cache import _cache_read, _key_hash  # noqa: F401
from .consolidation import _cloud, _fresh  # noqa: F401
from .journal import _Journal  # noqa: F401
from .limits import _concurrent  # noqa: F401
from .search import _search  # noqa: F401

__all__ = ["CompactionResult", "Limits", "LimitStage", "PreparationError", "PreparationWarning",
           "Prepared", "ServoSettings", "cache_dir",
           "check_limits_range", "consolidate", "void_ratio_limits", "prepare_sample",
           "prepare_at_density", "target_void_ratio",
           "prepare_to_targets", "reachable_states", "void_ratio_of",
           "shape_curve", "shape_inverse", "fit_shape", "to_shearing_material",
           "to_shearing_timestep",
           "Check", "Progress", "CONCURRENT_LIMITS", "GAS_RATE_FACTOR", "GAS_STRESS",
           "LIMIT_STAGES", "MIN_RANGE_TOLERANCES", "PARTIAL_KIND", "PARTIAL_VERSION",
           "PROTOCOL_VERSION", "SHAPE_RANGE"]

#: compact e_max and e_min at the same time, in two threads of one engine thread each
#: (results are the same bits as one after the other): None decides
#: (:func:`.limits._concurrent`), True or False forces it. Read at every call, from here.
CONCURRENT_LIMITS: bool | None = None
