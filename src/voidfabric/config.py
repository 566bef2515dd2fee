"""Validated configuration of an undrained cyclic simple shear test, and its named presets.

A :class:`RunConfig` holds every parameter of a run in five sections plus two top-level values::

    [material]   young, poisson, density, friction, local_damping, viscous_damping
    [sample]     n_particles, r_min, r_max, seed, thickness, target_dr, ...
    [test]       csr, sigma_v0, shear_rate, inertial_number, liquefaction_threshold,
                 post_cycles, max_strain, max_cycles
    [records]    per_half_cycle_pre, per_half_cycle_post, snapshot_every_post
    [numerics]   dt, dt_safety, chunk_steps, threads
    name, checkpoint_every

The sections are pydantic models (frozen: change a configuration with
:meth:`RunConfig.with_overrides`). Types are strict: a boolean or a string is not a number, a
float is not an integer; an optional value may be written ``"auto"`` (TOML has no null).

Units are SI everywhere inside (m, kg, s, Pa); kPa and percent appear only in displays.
Values left as ``None`` ("auto") are resolved by :meth:`RunConfig.resolved`, whose dict is what
a run stores in its ``config.json``.

Every field is classified for the preparation cache (``key`` in its ``json_schema_extra``):
``"sample"`` fields make :meth:`RunConfig.sample_key` (the cloud and e_max/e_min),
``"prepared"`` fields are added to it in :meth:`RunConfig.prepared_key` (the prepared sample),
``"run"`` fields affect the run only. A new field must say which.

Defaults and their justification (the method leaves these to the practitioner):

* ``density`` 2650 kg/m^3 (quartz), ``friction`` 0.5 during shearing.
* ``local_damping`` 0.02: Cundall's non-viscous damping acts on the *fluctuating* velocity only;
  0.02 removes 2 % of the work of the unbalanced force per oscillation, enough to kill
  high-frequency ringing of the quasi-static pre-liquefaction phase but small against the
  collisional and frictional dissipation that governs post-liquefaction flow (values of 0.1-0.7
  used for static preparation would make the flow artificially viscous).
* ``viscous_damping`` 0.0 (no dashpot: the engine's contact-level viscous damping is off; the
  Hertz-Mindlin law of docs/explanation/method.md has none).
* Preparation uses a larger local damping (``sample.prep_local_damping`` 0.3) purely to reach
  static equilibrium faster; it is a numerical device and is replaced by ``local_damping`` before
  shearing, when the packing is re-equilibrated.
* ``shear_rate`` auto: gamma_dot = I / (d50 sqrt(rho / p)) with I = ``inertial_number`` = 1e-3 at
  p = ``sigma_v0``, d50 the median diameter of the size distribution (m).

Errors are :class:`voidfabric.errors.ConfigError` with one line naming the file (when there is
one), the dotted field and the value.
"""

from __future__ import annotations

import copy
import difflib
import math
import os
from pathlib import Path
from typing import Annotated, Any

import tomli_w
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    field_validator,
    model_validator,
)

from .errors import ConfigError

try:  # Python >= 3.11
    import tomllib as _toml
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as _toml  # type: ignore[no-redef]

__all__ = [
    "MaterialConfig",
    "SampleConfig",
    "TestConfig",
    "RecordsConfig",
    "NumericsConfig",
    "RunConfig",
    "SAMPLES",
    "CASES",
    "QUICK",
    "KEY_CLASSES",
    "MAX_PARTICLES",
    "BYTES_PER_PARTICLE",
    "median_radius",
    "mean_radius",
]

#: the classes of :func:`_field`'s ``key``: sample key, prepared key, or the run only
KEY_CLASSES = ("sample", "prepared", "run")
#: the most particles a configuration accepts (a typo guard; memory is checked separately)
MAX_PARTICLES = 10_000_000
#: estimated peak memory per particle (bytes) of a run: about 0.45 kB of engine state and
#: 0.9 kB of tessellation measured at 200,000 disks, times 3 for compiled-code buffers and
#: copies (snapshots, checkpoints) that the measurement does not see
BYTES_PER_PARTICLE = 4096


def _auto(value: Any) -> Any:
    """``"auto"`` (any case) stands for None: TOML has no null."""
    return None if isinstance(value, str) and value.strip().lower() == "auto" else value


AutoFloat = Annotated[float | None, BeforeValidator(_auto)]
AutoInt = Annotated[int | None, BeforeValidator(_auto)]


def _field(default: Any, key: str, doc: str, *,
           key_if_set: bool = False, key_unless_equal: str | None = None,
           why: str | None = None, **constraints: Any) -> Any:
    """A model field with its documentation, its cache-key class and its range.

    ``key`` is one of :data:`KEY_CLASSES`; ``key_if_set`` leaves it out of the key while it
    is None (an optional control: a configuration that does not use it keeps the key it has
    without it); ``key_unless_equal`` names a field of the same section whose resolved value
    this one's resolved value leaves out of the key (the value that reproduces what the key
    meant before the field existed); ``why`` is appended to a range error.
    """
    if key not in KEY_CLASSES:  # pragma: no cover - a programming error
        raise ValueError(f"key class {key!r} not in {KEY_CLASSES}")
    extra: dict[str, Any] = {"key": key}
    if key_if_set:
        extra["key_if_set"] = True
    if key_unless_equal is not None:
        extra["key_unless_equal"] = key_unless_equal
    if why is not None:
        extra["why"] = why
    return Field(default, description=doc, json_schema_extra=extra, **constraints)


class _Combination(ValueError):
    """A cross-field error: ``template`` names fields as ``{field}``, rendered as
    ``section.field = value``; ``{prefix}`` is the section's dotted prefix."""

    def __init__(self, template: str, **values: Any) -> None:
        super().__init__(template)
        self.template = template
        self.values = values


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, allow_inf_nan=False,
                              validate_default=True)


# --------------------------------------------------------------------------------------------
# sections
# --------------------------------------------------------------------------------------------
class MaterialConfig(_Section):
    """Particle material and contact law parameters (SI)."""

    young: float = _field(70e9, "sample", "Young's modulus E (Pa)", ge=1e3, le=1e13,
                          why="a physical solid: soft gels ~1e3 Pa to diamond ~1e12 Pa")
    poisson: float = _field(0.3, "sample", "Poisson ratio nu (-)", gt=-1.0, lt=0.5)
    density: float = _field(2650.0, "sample", "particle density rho (kg/m^3)", ge=1.0, le=1e5,
                            why="a physical solid: foams ~10 kg/m^3 to osmium ~2.3e4 kg/m^3")
    friction: float = _field(0.5, "prepared", "inter-particle friction during shearing (-)",
                             ge=0)
    local_damping: float = _field(0.02, "prepared",
                                  "Cundall local non-viscous damping during shearing (-)",
                                  ge=0, lt=1)
    viscous_damping: float = _field(0.0, "sample", "contact viscous damping ratio (-)", ge=0)


#: the preparation's own timestep factor (docs/explanation/validation.md): its compactions are
#: damped and quasi-static; the e_max, e_min and prepared e it gives match those at 0.3 within
#: the seed spread
PREP_DT_SAFETY = 0.6
#: prior shape c of the density search's model of e(friction) (docs/explanation/validation.md)
SEARCH_SHAPE = 0.22
#: the largest sample whose e_max and e_min are measured on the sample's own cloud; a larger
#: sample takes them from a reference cloud of this many disks (``sample.limits_particles``).
#: Why: the frictionless e_min compaction's steps grow with the sample (416,000 at 4,000 disks,
#: 1,086,000 at 16,000), while the target e moves by less than the density tolerance (0.0013 on
#: average over five seeds at 16,000 disks; docs/explanation/protocol.md)
LIMITS_PARTICLES = 4000


class SampleConfig(_Section):
    """The granular sample and its preparation (SI)."""

    n_particles: int = _field(4000, "sample", "number of disks", ge=2, le=MAX_PARTICLES)
    r_min: float = _field(0.15e-3, "sample",
                          "smallest radius (m); radii uniform by number in [r_min, r_max]",
                          ge=1e-9, le=10.0, why="grains from 1 nm to 10 m")
    r_max: float = _field(0.45e-3, "sample", "largest radius (m)", ge=1e-9, le=10.0,
                          why="grains from 1 nm to 10 m")
    seed: int = _field(1, "sample", "seed of the numpy Generator that makes the cloud", ge=0)
    limits_seed: AutoInt = _field(
        None, "prepared", "seed of the cloud whose e_max and e_min set the target void ratio "
        "(-): one limits_seed prepares every seed of a study at one e, instead of each at its "
        "own cloud's limits (which differ from seed to seed by about 0.002 in e at 4,000 "
        "disks); auto = this sample's seed", key_if_set=True, ge=0)
    limits_particles: AutoInt = _field(
        None, "prepared", "number of disks of the reference sample whose compactions measure "
        "e_max and e_min (-): the limits are a property of the material (its size "
        "distribution and friction), measured like a laboratory's on a specimen of a standard "
        "size; auto = the sample's own size up to LIMITS_PARTICLES (4,000) disks, that many "
        "above it", key_unless_equal="n_particles", ge=2, le=MAX_PARTICLES)
    thickness: AutoFloat = _field(None, "sample",
                                  "out-of-plane thickness t (m); auto = mean diameter", gt=0)
    target_dr: AutoFloat = _field(0.62, "prepared",
                                  "nominal relative density Dr (fraction, 0..1) of the target "
                                  "e = e_max - Dr (e_max - e_min); None when void_ratio states "
                                  "the target", ge=0, le=1)
    void_ratio: AutoFloat = _field(None, "prepared",
                                   "target void ratio e (-), stated instead of target_dr",
                                   key_if_set=True, gt=0)
    e_max: AutoFloat = _field(None, "prepared",
                              "stated maximum void ratio (-) (with e_min, as a publication "
                              "states it), used with target_dr instead of the engine's",
                              key_if_set=True, gt=0)
    e_min: AutoFloat = _field(None, "prepared",
                              "stated minimum void ratio (-) (with e_max)", key_if_set=True,
                              gt=0)
    name: str = _field("Dr62", "run", 'label of the sample (preset name or "custom")')
    cloud_fraction: float = _field(0.45, "sample",
                                   "solid area fraction of the initial loose cloud (-)",
                                   gt=0, le=0.5)
    consolidation_stress: AutoFloat = _field(None, "sample",
                                             "isotropic stress (Pa); auto = test.sigma_v0",
                                             gt=0)
    stress_tolerance: float = _field(0.005, "sample",
                                     "|sigma_ii/target - 1| allowed at consolidation (-)",
                                     gt=0, le=0.05)
    unbalanced_tolerance: float = _field(1e-3, "sample",
                                         "unbalanced-force ratio for equilibrium (-)", gt=0, lt=1)
    e_tolerance: float = _field(0.002, "prepared",
                                "|e - e(Dr)| allowed after the friction search (-)", gt=0, lt=0.1)
    emax_friction: float = _field(1.0, "sample",
                                  '"very high" friction of the e_max compaction (-)')
    emin_friction: float = _field(0.0, "sample", "friction of the e_min compaction (-)", ge=0)
    prep_local_damping: float = _field(0.3, "sample", "local damping during preparation only (-)",
                                       ge=0, lt=1)
    prep_strain_rate: AutoFloat = _field(None, "sample",
                                         "servo strain-rate cap (1/s); auto from I = 1e-2", gt=0)
    max_search_iterations: int = _field(14, "prepared",
                                        "friction evaluations of the density search", ge=2)
    preconsolidation_ratio: AutoFloat = _field(
        None, "prepared", "the density search's compactions go to this multiple of the "
        "consolidation stress first, then back to it (an overconsolidation ratio, -): the "
        "contacts closed at the higher stress open again on unloading while the void ratio "
        "stays, so Z falls at the same e; auto = 1 (normally consolidated)",
        key_if_set=True, ge=1.0, le=100.0)
    target_Z: AutoFloat = _field(
        None, "prepared", "target coordination number Z = 2 N_c / N_p (all particles) at the "
        "end of consolidation (-), reached with preconsolidation_ratio beside the friction "
        "search's e; auto = not controlled", key_if_set=True, gt=2.0, lt=6.0)
    Z_tolerance: float = _field(0.03, "run", "|Z - target_Z| allowed (-)", gt=0, le=0.5)
    max_Z_iterations: int = _field(6, "run", "preconsolidation ratios tried to reach target_Z (-)",
                                   ge=2, le=20)
    servo_gain: AutoFloat = _field(None, "sample",
                                   "servo strain rate (1/s) per unit relative stress error; "
                                   "auto = prep_strain_rate (full rate only at 100 % error)",
                                   gt=0)
    prep_dt_safety: AutoFloat = _field(PREP_DT_SAFETY, "sample",
                                       "fraction of the critical timestep used by the "
                                       "preparation's compactions when the timestep is "
                                       "automatic (-); auto = numerics.dt_safety (the "
                                       "shear's factor)", key_if_set=True, gt=0, le=1)
    search_shape: AutoFloat = _field(SEARCH_SHAPE, "prepared",
                                     "prior c of the e(friction) model that places the density "
                                     "search's evaluations (-); auto = no model: the "
                                     "secant in sqrt(friction)", key_if_set=True,
                                     gt=0)

    @model_validator(mode="before")
    @classmethod
    def _void_ratio_replaces_dr(cls, data: Any) -> Any:
        # a void ratio states the target: the default target_dr does not apply then
        if (isinstance(data, dict) and _auto(data.get("void_ratio")) is not None
                and "target_dr" not in data):
            data = {**data, "target_dr": None}
        return data

    @property
    def target_from(self) -> str:
        """How the target is stated: ``"dr"`` (target_dr with the engine's e_max and e_min),
        ``"void_ratio"``, or ``"stated_limits"`` (target_dr with the stated e_max, e_min)."""
        if self.void_ratio is not None:
            return "void_ratio"
        return "stated_limits" if self.e_max is not None else "dr"

    @model_validator(mode="after")
    def _combinations(self) -> SampleConfig:
        e_max, e_min, e = self.e_max, self.e_min, self.void_ratio
        if (e_max is None) != (e_min is None):
            given, missing = ("e_max", "e_min") if e_min is None else ("e_min", "e_max")
            raise _Combination(f"{{{given}}} without {{prefix}}{missing}: state both limits or "
                               "neither", **{given: getattr(self, given)})
        if e_max is not None and e_max <= e_min:
            raise _Combination("{e_max} <= {e_min}: the loosest state has the larger void "
                               "ratio", e_max=e_max, e_min=e_min)
        if e is not None and e_max is not None:
            raise _Combination("{void_ratio} with {e_max} and {e_min}: state the target one "
                               "way (a void ratio, or the limits with target_dr)",
                               void_ratio=e, e_max=e_max, e_min=e_min)
        if e is not None and self.target_dr is not None:
            raise _Combination("{void_ratio} with {target_dr}: state the target one way "
                               '(target_dr = "auto" with a void ratio)', void_ratio=e,
                               target_dr=self.target_dr)
        if e is None and self.target_dr is None:
            raise _Combination("{target_dr}: no target: state {prefix}target_dr or "
                               "{prefix}void_ratio", target_dr=None)
        if self.r_min > self.r_max:
            raise _Combination("{r_min} > {r_max}: the smallest radius must not exceed the "
                               "largest", r_min=self.r_min, r_max=self.r_max)
        if self.emax_friction <= self.emin_friction:
            raise _Combination("{emax_friction} <= {emin_friction}: the loosest state needs the "
                               "higher friction", emax_friction=self.emax_friction,
                               emin_friction=self.emin_friction)
        return self


class TestConfig(_Section):
    """The undrained cyclic simple shear loading (SI)."""

    __test__ = False  # not a pytest test class

    csr: float = _field(0.25, "run", "cyclic stress ratio tau_cyc / sigma'_v0 (-)", gt=0, lt=1,
                        why="tau_cyc = CSR sigma'_v0 must stay below the initial vertical "
                            "stress")
    sigma_v0: float = _field(100e3, "run", "initial vertical effective stress (Pa)", gt=0)
    shear_rate: AutoFloat = _field(None, "run", "|gamma_dot| (1/s); auto from inertial_number",
                                   gt=0)
    inertial_number: float = _field(1e-3, "run",
                                    "I = gamma_dot d50 sqrt(rho/p) at p = sigma_v0 (-)",
                                    gt=0, le=0.1)
    rate_factor: float = _field(1.0, "run",
                                "multiplies the shear rate (rate-sensitivity studies) (-)", gt=0)
    liquefaction_threshold: float = _field(0.5e3, "run",
                                           "initial liquefaction when sigma'_v < this (Pa)", gt=0)
    post_cycles: int = _field(10, "run", "stop after this many cycles after initial liquefaction",
                              ge=0)
    max_strain: float = _field(1.0, "run", "stop when |gamma| reaches this (-)", gt=0)
    max_cycles: int = _field(300, "run", "stop after this many loading cycles (-)", ge=1)

    @model_validator(mode="after")
    def _combinations(self) -> TestConfig:
        if self.liquefaction_threshold >= self.sigma_v0:
            raise _Combination("{liquefaction_threshold} >= {sigma_v0}: the sample would start "
                               "liquefied", liquefaction_threshold=self.liquefaction_threshold,
                               sigma_v0=self.sigma_v0)
        return self


class RecordsConfig(_Section):
    """What is recorded, and how often (fields affect the run only: ``key="run"``)."""

    per_half_cycle_pre: int = _field(30, "run", "records per half cycle before liquefaction",
                                     ge=1)
    per_half_cycle_post: int = _field(60, "run", "records per half cycle after liquefaction",
                                      ge=50, why="each post-liquefaction half cycle must be "
                                                 "resolved (docs/explanation/method.md)")
    snapshot_every_post: int = _field(15, "run",
                                      "after liquefaction, a snapshot every this many records",
                                      ge=1)
    liquefaction_checks_per_half_cycle: int = _field(64, "run",
                                                     "sigma'_v checks per half cycle before "
                                                     "liquefaction", ge=1)
    schedule: dict[str, Any] | None = _field(
        None, "run", "record schedule: writer (series, snapshots, events, checkpoint) -> "
        "trigger table (voidfabric.protocols.triggers, checked when the run starts); the "
        "writers not named keep the schedule derived from the fields above")

    @model_validator(mode="after")
    def _combinations(self) -> RecordsConfig:
        if self.liquefaction_checks_per_half_cycle < self.per_half_cycle_pre:
            raise _Combination("{liquefaction_checks_per_half_cycle} < {per_half_cycle_pre}: "
                               "every record is also a check",
                               liquefaction_checks_per_half_cycle=(
                                   self.liquefaction_checks_per_half_cycle),
                               per_half_cycle_pre=self.per_half_cycle_pre)
        return self


class NumericsConfig(_Section):
    """Time integration and compute settings."""

    dt: AutoFloat = _field(None, "sample",
                           "fixed timestep (s); auto = from the contact stiffness", gt=0)
    dt_safety: float = _field(0.6, "sample",
                              "fraction of the critical timestep used when automatic (-)",
                              gt=0, le=1)
    dt_floor_overlap: float = _field(1e-4, "run",
                                     "floor of the shear's automatic timestep: the critical "
                                     "estimate is never taken above that of a contact of the "
                                     "two smallest disks at this overlap, a fraction of "
                                     "r_min (-); the preparation keeps 1e-3 "
                                     "(docs/explanation/validation.md)", gt=0, le=0.1)
    chunk_steps: int = _field(2000, "sample", "most steps per engine call between checks (-)",
                              ge=1)
    threads: AutoInt = _field(None, "run", "numba threads; auto = the engine default", ge=1)


SECTIONS: dict[str, type[_Section]] = {
    "material": MaterialConfig,
    "sample": SampleConfig,
    "test": TestConfig,
    "records": RecordsConfig,
    "numerics": NumericsConfig,
}
TOP_LEVEL = ("name", "checkpoint_every", "protocol")

#: the study's three samples (the study's Table 1): name -> nominal Dr (fraction)
SAMPLES: dict[str, float] = {"Dr46": 0.46, "Dr62": 0.62, "Dr74": 0.74}
#: the study's nine loading cases (the study's Table 1): sample -> CSRs; the middle one is the
#: sample's preset CSR. The one case table of the package (sweep and study use it).
CASES: dict[str, tuple[float, ...]] = {
    "Dr46": (0.16, 0.18, 0.20),
    "Dr62": (0.22, 0.25, 0.28),
    "Dr74": (0.30, 0.35, 0.40),
}
#: the ``--quick`` case: the Dr62 sample at CSR 0.25 in miniature (800 disks), sheared twice as
#: fast (I = 2e-3), that liquefies in its 7th cycle and then shows cyclic mobility through 5
#: post-liquefaction cycles: flow strains, jamming points and a hardening state line
#: (docs/explanation/validation.md). Smaller samples classify their records worse (Z and E_d
#: are noisier), and their cycles to liquefaction scatter more from seed to seed. Its
#: preparation tolerances are relaxed (e 0.004, unbalanced force 5e-3) for speed; it keeps
#: compactions at the shear's timestep factor, the secant density search and the shear's
#: timestep floor 1e-3 r_min, with which this sample shows all of the above.
QUICK: dict[str, Any] = {
    "name": "quick",
    "sample.name": "quick",
    "sample.n_particles": 800,
    "sample.target_dr": 0.62,
    "sample.seed": 7,
    "sample.unbalanced_tolerance": 5e-3,
    "sample.e_tolerance": 0.004,
    "sample.max_search_iterations": 8,
    "sample.prep_dt_safety": "auto",
    "sample.search_shape": "auto",
    "test.csr": 0.25,
    "test.post_cycles": 5,
    "test.rate_factor": 2.0,
    "test.max_strain": 1.0,
    "test.max_cycles": 40,
    "numerics.dt_floor_overlap": 1e-3,
}

#: named parameter sets: a protocol's values apply under the ones a configuration states (a
#: preset's, a file's, an override's). "voidfabric" is the package's own defaults. "published"
#: is the set calibrated to the reference study's sample state and liquefaction resistance
#: (docs/study/calibration.md): the engine's own e_max and e_min, with which the Dr62 sample
#: has the published coordination number at the start of shearing (the publication's stated
#: limits give it 0.12 less, out of the preparation's reach), and the unstated shearing
#: friction and local damping chosen by the calibration screen of the Dr46 resistance (the
#: nearest set found: at 4,000 disks it meets the published cycles at CSR 0.16 and liquefies
#: three to four times later at 0.18 and 0.20; no defensible set meets all three). Its samples
#: share one cloud's limits (seed 1) and meet their void ratio within 0.001, because its
#: cycles to liquefaction change by factors within the 0.002-in-e scatter of each seed's own
#: limits.
PROTOCOLS: dict[str, dict[str, Any]] = {
    "voidfabric": {},
    "published": {
        "material.friction": 0.8,
        "material.local_damping": 0.05,
        "sample.limits_seed": 1,
        "sample.e_tolerance": 0.001,
    },
}

#: short flag names accepted by :meth:`RunConfig.from_preset` / ``with_overrides``
ALIASES: dict[str, str] = {
    "csr": "test.csr",
    "particles": "sample.n_particles",
    "n_particles": "sample.n_particles",
    "post_cycles": "test.post_cycles",
    "seed": "sample.seed",
    "dr": "sample.target_dr",
    "target_dr": "sample.target_dr",
    "void_ratio": "sample.void_ratio",
    "friction": "material.friction",
    "rate_factor": "test.rate_factor",
    "shear_rate": "test.shear_rate",
    "max_strain": "test.max_strain",
    "max_cycles": "test.max_cycles",
    "dt": "numerics.dt",
    "threads": "numerics.threads",
}


def median_radius(r_min: float, r_max: float) -> float:
    """Median radius (m) of radii uniform by number on [r_min, r_max]."""
    return 0.5 * (r_min + r_max)


def mean_radius(r_min: float, r_max: float) -> float:
    """Mean radius (m) of radii uniform by number on [r_min, r_max]."""
    return 0.5 * (r_min + r_max)


def physical_memory() -> int | None:
    """Physical memory of this machine (bytes), None when the system does not say."""
    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):  # pragma: no cover - not POSIX
        return None


# --------------------------------------------------------------------------------------------
# errors: one line naming the file, the dotted field and the value
# --------------------------------------------------------------------------------------------
def _where(source: str | None) -> str:
    return f"{source}: " if source else ""


def _suggest(name: str, options: list[str]) -> str:
    close = difflib.get_close_matches(name, options, n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _model_at(loc: tuple[str, ...]) -> type[BaseModel] | None:
    """The model that holds the field at ``loc`` (RunConfig for top-level names)."""
    if len(loc) == 1:
        return RunConfig
    return SECTIONS.get(loc[0]) if len(loc) == 2 else None


def _range_text(loc: tuple[str, ...]) -> str:
    """'must be in (0, 1)', 'must be >= 2', ... from the field's declared bounds."""
    model = _model_at(loc)
    info = model.model_fields.get(loc[-1]) if model is not None else None
    if info is None:  # pragma: no cover - every ranged field is a declared one
        return "out of range"
    low = high = None
    for m in info.metadata:
        for attr, side in (("gt", "("), ("ge", "[")):
            if getattr(m, attr, None) is not None:
                low = (side, getattr(m, attr))
        for attr, side in (("lt", ")"), ("le", "]")):
            if getattr(m, attr, None) is not None:
                high = (side, getattr(m, attr))
    if low and high:
        text = f"must be in {low[0]}{low[1]:g}, {high[1]:g}{high[0]}"
    elif low:
        text = f"must be {'>' if low[0] == '(' else '>='} {low[1]:g}"
    elif high:  # pragma: no cover - no field has only an upper bound
        text = f"must be {'<' if high[0] == ')' else '<='} {high[1]:g}"
    else:  # pragma: no cover
        text = "out of range"
    why = (info.json_schema_extra or {}).get("why")
    return f"{text}: {why}" if why else text


_TYPE_TEXT = {
    "int_type": "expected an integer",
    "int_parsing": "expected an integer",
    "float_type": "expected a number",
    "float_parsing": "expected a number",
    "string_type": "expected a string",
    "finite_number": "must be finite",
}
_RANGE_TYPES = {"greater_than", "greater_than_equal", "less_than", "less_than_equal"}


def _message(exc: ValidationError, source: str | None) -> str:
    """The first error of ``exc`` as one line (the count of the others appended)."""
    errors = exc.errors()
    err = errors[0]
    loc = tuple(str(p) for p in err["loc"])
    dotted = ".".join(loc)
    kind = err["type"]
    value = err.get("input")
    error = (err.get("ctx") or {}).get("error")
    if kind == "extra_forbidden":
        if len(loc) == 1 and isinstance(value, dict):
            text = f"unknown section [{dotted}]{_suggest(dotted, list(SECTIONS))}"
        elif len(loc) == 1:
            text = f"unknown key {dotted!r}{_suggest(dotted, [*TOP_LEVEL, *SECTIONS])}"
        elif isinstance(value, dict):
            text = f"unknown table [{dotted}]"
        else:
            model = _model_at(loc)
            names = [f"{loc[0]}.{k}" for k in model.model_fields] if model else []
            text = f"unknown key {dotted!r}{_suggest(dotted, names)}"
    elif kind in ("model_type", "model_attributes_type", "dict_type") and len(loc) == 1:
        text = f"[{dotted}] must be a table, got {value!r}"
    elif isinstance(error, _Combination):
        prefix = f"{dotted}." if dotted else ""
        text = error.template.format(prefix=prefix, **{
            k: f"{prefix}{k} = {v!r}" for k, v in error.values.items()})
    else:
        if kind in _TYPE_TEXT:
            why = _TYPE_TEXT[kind]
            if isinstance(value, bool) and kind != "string_type":
                why += " (a boolean is not a number)"
        elif kind in _RANGE_TYPES:
            why = _range_text(loc)
        elif error is not None:
            why = str(error)
        else:
            why = err["msg"]
        text = f"{dotted} = {value!r}: {why}"
    if len(errors) > 1:
        text += f" (and {len(errors) - 1} more)"
    return _where(source) + text.replace("\n", " ")


# --------------------------------------------------------------------------------------------
# layers of values: nested dicts merged in order, validated once
# --------------------------------------------------------------------------------------------
def _plain(value: Any) -> Any:
    """numpy scalars as Python values (``.item()``), recursively; other values unchanged."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_plain(v) for v in value)
    item = getattr(value, "item", None)
    if item is not None and type(value).__module__ == "numpy" and getattr(value, "ndim", 1) == 0:
        return item()
    return value


def _nested(flat: dict[str, Any], source: str | None) -> dict[str, Any]:
    """Dotted keys (``test.csr``, ``test__csr``) or short names -> the nested TOML layout."""
    out: dict[str, Any] = {}
    for raw, value in flat.items():
        if value is None:
            continue
        dotted = ALIASES.get(raw, raw).replace("__", ".")
        dotted = ALIASES.get(dotted, dotted)
        parts = dotted.split(".")
        if len(parts) == 1:
            if dotted not in TOP_LEVEL:
                opts = [*TOP_LEVEL, *SECTIONS, *ALIASES]
                raise ConfigError(f"{_where(source)}unknown key {raw!r}{_suggest(raw, opts)}")
            out[dotted] = _plain(value)
            continue
        if len(parts) != 2 or parts[0] not in SECTIONS:
            raise ConfigError(f"{_where(source)}unknown section {parts[0]!r} in {dotted!r}"
                              f"{_suggest(parts[0], list(SECTIONS))}")
        out.setdefault(parts[0], {})[parts[1]] = _plain(value)
    return out


#: the ways of stating a sample's target: a layer that states one replaces the others' values
_TARGET_WAYS = {"void_ratio": ("target_dr", "e_max", "e_min"), "target_dr": ("void_ratio",),
                "e_max": ("void_ratio",), "e_min": ("void_ratio",)}


def _merge(base: dict[str, Any], layer: dict[str, Any]) -> dict[str, Any]:
    """``layer`` over ``base`` (one level of sections); neither is modified.

    A layer that states the sample's target one way (``_TARGET_WAYS``) replaces what the base
    stated another way (a void ratio in a file replaces a preset's Dr); two ways stated in one
    layer are left for the validation to refuse.
    """
    out = copy.deepcopy(base)
    sample, base_sample = layer.get("sample"), out.get("sample")
    if isinstance(sample, dict) and isinstance(base_sample, dict):
        for way, others in _TARGET_WAYS.items():
            if _auto(sample.get(way)) is not None:
                for other in others:
                    base_sample.pop(other, None)
    for key, value in layer.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = {**out[key], **copy.deepcopy(value)}
        else:
            out[key] = copy.deepcopy(value)
    return out


# --------------------------------------------------------------------------------------------
# the run configuration
# --------------------------------------------------------------------------------------------
class RunConfig(BaseModel):
    """The complete, validated configuration of one test (see the module docstring)."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, allow_inf_nan=False,
                              validate_default=True)

    material: MaterialConfig = Field(default_factory=MaterialConfig)
    sample: SampleConfig = Field(default_factory=SampleConfig)
    test: TestConfig = Field(default_factory=TestConfig)
    records: RecordsConfig = Field(default_factory=RecordsConfig)
    numerics: NumericsConfig = Field(default_factory=NumericsConfig)
    name: str | None = _field(None, "run",
                              "case name (folder name under runs/); auto from sample and CSR")
    checkpoint_every: float = _field(300.0, "run", "wall-clock seconds between checkpoints (s)",
                                     ge=0.01, why="a checkpoint takes milliseconds at least; "
                                                  "at most 100 per second")
    protocol: str = _field("voidfabric", "run",
                           "named parameter set (PROTOCOLS) applied under the values stated "
                           "explicitly: \"voidfabric\" (the package's defaults) or "
                           "\"published\" (calibrated to the published sample state and "
                           "resistance)")
    _source: str | None = PrivateAttr(default=None)

    @field_validator("name")
    @classmethod
    def _plain_folder_name(cls, value: str | None) -> str | None:
        if value is not None and (not value or "/" in value or value[0] == "."
                                  or not value.isprintable()):
            raise ValueError("must be a plain folder name")
        return value

    @property
    def source(self) -> str | None:
        """The file this configuration was read from (None when built in Python)."""
        return self._source

    def __eq__(self, other: object) -> bool:
        """Equal values (the source file is not compared)."""
        if not isinstance(other, RunConfig):
            return NotImplemented
        return self.model_dump() == other.model_dump()

    __hash__ = None  # type: ignore[assignment]

    # ---- construction ------------------------------------------------------------------
    @classmethod
    def _build(cls, data: Any, source: str | None, *, check_memory: bool = True) -> RunConfig:
        """Validate ``data`` (nested dict); ConfigError with one line on failure."""
        if not isinstance(data, dict):
            raise ConfigError(f"{_where(source)}expected a table of sections, got "
                              f"{type(data).__name__}")
        name = data.get("protocol", "voidfabric")
        if not isinstance(name, str) or name not in PROTOCOLS:
            raise ConfigError(f"{_where(source)}protocol = {name!r}: unknown"
                              f"{_suggest(str(name), list(PROTOCOLS))}; choose one of "
                              f"{', '.join(PROTOCOLS)}")
        if PROTOCOLS[name]:
            data = _merge(_nested(PROTOCOLS[name], None), data)
        try:
            cfg = cls.model_validate(data)
        except ValidationError as exc:
            raise ConfigError(_message(exc, source)) from None
        cfg._source = source
        if check_memory:
            cfg.check_memory()
        return cfg

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str | None = None) -> RunConfig:
        """Build and validate from a nested dict (the TOML layout); ``source`` names the file."""
        return cls._build(_plain(data), source)

    @classmethod
    def from_toml(cls, path: str | Path, **overrides: Any) -> RunConfig:
        """Read a TOML file (sections as in the module docstring), then apply ``overrides``.

        A ``preset = "Dr62"`` top-level key starts from that sample's preset (or ``"quick"``).
        """
        p = Path(path)
        try:
            raw = p.read_bytes()
        except FileNotFoundError:
            raise ConfigError(f"{p}: no such configuration file") from None
        except OSError as exc:
            raise ConfigError(f"{p}: cannot read ({exc.strerror or exc})") from None
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ConfigError(f"{p}: not a UTF-8 text file (byte 0x{raw[exc.start]:02x} at "
                              f"offset {exc.start}); a configuration is a TOML text "
                              "file") from None
        try:
            data = _toml.loads(text)
        except _toml.TOMLDecodeError as exc:
            msg = str(exc).replace("\n", " ")
            raise ConfigError(f"{p}: not valid TOML ({msg})") from None
        preset = data.pop("preset", None)
        base: dict[str, Any] = {}
        if preset is not None:
            names = [*SAMPLES, "quick"]
            if preset not in names:
                raise ConfigError(f"{p}: preset = {preset!r}: unknown"
                                  f"{_suggest(str(preset), names)}; choose one of "
                                  f"{', '.join(names)}")
            base = cls._preset_layers(preset if preset != "quick" else None,
                                      quick=preset == "quick")
        if overrides.get("protocol") is not None:
            data["protocol"] = overrides.pop("protocol")
        cfg = cls._build(_merge(base, data), str(p))
        if overrides:
            cfg = cfg.with_overrides(**overrides)
        return cfg

    @classmethod
    def _preset_layers(cls, sample: str | None, *, quick: bool) -> dict[str, Any]:
        """The nested values of a preset (the quick case and/or a study sample)."""
        data: dict[str, Any] = _nested(QUICK, "--quick") if quick else {}
        if sample is not None or not quick:
            sname = sample or "Dr62"
            if sname not in SAMPLES:
                raise ConfigError(f"sample = {sname!r}: unknown{_suggest(sname, list(SAMPLES))}; "
                                  f"choose one of {', '.join(SAMPLES)}")
            layer: dict[str, Any] = {"sample": {"name": sname, "target_dr": SAMPLES[sname]}}
            if not quick:
                layer["test"] = {"csr": CASES[sname][1]}
            data = _merge(data, layer)
        return data

    @classmethod
    def from_preset(
        cls,
        sample: str | None = None,
        csr: float | None = None,
        *,
        quick: bool = False,
        **overrides: Any,
    ) -> RunConfig:
        """A study case (the study's Table 1) or the quick case, with ``overrides``.

        ``sample`` is one of ``Dr46``, ``Dr62``, ``Dr74`` (None = Dr62 or, with ``quick``, the
        quick sample); ``csr`` defaults to the sample's middle CSR (0.18, 0.25, 0.35).
        ``overrides`` are dotted keys (``"test.post_cycles"``) or short names (``particles``,
        ``post_cycles``, ``seed``, ``csr``...), given as ``**{"test.csr": 0.3}`` or keywords.
        """
        data = cls._preset_layers(sample, quick=quick)
        data = _merge(data, _nested({"test.csr": csr}, None))
        data = _merge(data, _nested(overrides, None))
        return cls._build(data, None)

    def with_overrides(self, **overrides: Any) -> RunConfig:
        """A validated copy with dotted-key or short-name overrides applied (None = keep).
        The ``protocol`` cannot change here: its values are already explicit in ``self``."""
        layer = _nested(overrides, None)
        if not layer:
            return self
        if layer.get("protocol", self.protocol) != self.protocol:
            raise ConfigError(f"protocol = {layer['protocol']!r}: a protocol is chosen when the "
                              "configuration is built (RunConfig.from_preset(protocol=...), "
                              "the TOML key or --protocol), not as an override")
        cfg = self._build(_merge(self.model_dump(), layer), None)
        cfg._source = self._source
        return cfg

    def check_memory(self, available: int | None = None) -> None:
        """ConfigError when the run would not fit in memory (``available`` bytes; None = this
        machine's physical memory), estimated at :data:`BYTES_PER_PARTICLE` per particle."""
        total = physical_memory() if available is None else available
        need = self.sample.n_particles * BYTES_PER_PARTICLE
        if total is not None and need > 0.8 * total:
            raise ConfigError(
                f"{_where(self.source)}sample.n_particles = {self.sample.n_particles}: needs "
                f"about {need / 1e9:.3g} GB ({BYTES_PER_PARTICLE} bytes per particle, an "
                f"estimate), more than 80 % of this machine's {total / 1e9:.3g} GB")

    # ---- derived values -------------------------------------------------------------------
    @property
    def d50(self) -> float:
        """Median particle diameter (m)."""
        return 2.0 * median_radius(self.sample.r_min, self.sample.r_max)

    @property
    def thickness(self) -> float:
        """Out-of-plane thickness t (m): given, or the mean particle diameter."""
        s = self.sample
        return s.thickness if s.thickness is not None else 2.0 * mean_radius(s.r_min, s.r_max)

    @property
    def consolidation_stress(self) -> float:
        """Isotropic consolidation stress (Pa)."""
        s = self.sample.consolidation_stress
        return s if s is not None else self.test.sigma_v0

    @property
    def shear_rate(self) -> float:
        """|gamma_dot| (1/s): given, or I / (d50 sqrt(rho / sigma_v0)), times rate_factor."""
        t = self.test
        base = t.shear_rate
        if base is None:
            base = t.inertial_number / (self.d50 * math.sqrt(self.material.density / t.sigma_v0))
        return base * t.rate_factor

    @property
    def inertial_number_v0(self) -> float:
        """Inertial number of the shear rate at p = sigma_v0 (-)."""
        return self.shear_rate * self.d50 * math.sqrt(self.material.density / self.test.sigma_v0)

    @property
    def limits_particles(self) -> int:
        """Disks of the reference sample whose compactions give e_max and e_min (-):
        ``sample.limits_particles``, or the sample's own size up to :data:`LIMITS_PARTICLES`."""
        s = self.sample
        if s.limits_particles is not None:
            return s.limits_particles
        return min(s.n_particles, LIMITS_PARTICLES)

    @property
    def prep_strain_rate(self) -> float:
        """Strain-rate cap of the consolidation servo (1/s)."""
        s = self.sample.prep_strain_rate
        if s is not None:
            return s
        return 1e-2 / (self.d50 * math.sqrt(self.material.density / self.consolidation_stress))

    @property
    def prep_dt_safety(self) -> float:
        """Timestep factor of the preparation's compactions (-): ``sample.prep_dt_safety``,
        or ``numerics.dt_safety`` when that is auto (a fixed ``numerics.dt`` overrides both)."""
        f = self.sample.prep_dt_safety
        return f if f is not None else self.numerics.dt_safety

    @property
    def target_text(self) -> str:
        """The sample's target for displays: ``Dr 62 %``, ``e 0.21`` or ``Dr 62 % of the
        stated e 0.25-0.15``."""
        s = self.sample
        if s.void_ratio is not None:
            return f"e {s.void_ratio:g}"
        text = f"Dr {100 * s.target_dr:g} %"
        if s.e_max is not None:
            text += f" of the stated e {s.e_max:g}-{s.e_min:g}"
        return text

    @property
    def tau_cyc(self) -> float:
        """Cyclic shear stress amplitude CSR x sigma'_v0 (Pa)."""
        return self.test.csr * self.test.sigma_v0

    @property
    def case_name(self) -> str:
        """The case label: ``name`` or e.g. ``Dr62_CSR0.25_N4000_s1``."""
        if self.name:
            return self.name
        s, t = self.sample, self.test
        label = f"{s.name}_CSR{t.csr:g}_N{s.n_particles}_s{s.seed}"
        if t.rate_factor != 1.0:
            label += f"_rate{t.rate_factor:g}"
        return label

    # ---- cache keys, derived from the fields' key classes -----------------------------------
    @classmethod
    def key_fields(cls) -> dict[str, list[tuple[str | None, str]]]:
        """Key class -> the (section or None for top level, field) pairs of that class."""
        out: dict[str, list[tuple[str | None, str]]] = {k: [] for k in KEY_CLASSES}
        places: list[tuple[str | None, type[BaseModel]]] = [(None, cls), *SECTIONS.items()]
        for sec, model in places:
            for name, info in model.model_fields.items():
                if sec is None and name in SECTIONS:
                    continue
                out[(info.json_schema_extra or {})["key"]].append((sec, name))
        return out

    def _key(self, classes: tuple[str, ...]) -> dict[str, Any]:
        res = self.resolved()
        fields = self.key_fields()
        key: dict[str, Any] = {}
        for kind in classes:
            for sec, name in fields[kind]:
                model = SECTIONS[sec] if sec else type(self)
                extra = model.model_fields[name].json_schema_extra or {}
                value = res[sec][name] if sec else res[name]
                if value is None and extra.get("key_if_set"):
                    continue
                same_as = extra.get("key_unless_equal")
                if same_as is not None and value == (res[sec] if sec else res)[same_as]:
                    continue
                key[name] = value
        return key

    def sample_key(self) -> dict[str, Any]:
        """Parameters that determine the cloud and e_max/e_min (cache key, JSON-able): the
        fields of key class ``"sample"``, automatic values resolved."""
        return self._key(("sample",))

    def prepared_key(self) -> dict[str, Any]:
        """Parameters that determine the prepared sample (cache key, JSON-able): the sample
        key and the fields of key class ``"prepared"``."""
        return self._key(("sample", "prepared"))

    # ---- stored forms ----------------------------------------------------------------------
    def resolved(self) -> dict[str, Any]:
        """Every parameter with the automatic ones filled in (JSON-able, SI units)."""
        out: dict[str, Any] = {sec: getattr(self, sec).model_dump() for sec in SECTIONS}
        out["sample"]["thickness"] = self.thickness
        out["sample"]["limits_particles"] = self.limits_particles
        out["sample"]["consolidation_stress"] = self.consolidation_stress
        out["sample"]["prep_strain_rate"] = self.prep_strain_rate
        out["sample"]["d50"] = self.d50
        out["sample"]["target_from"] = self.sample.target_from
        out["test"]["shear_rate"] = self.shear_rate
        out["test"]["inertial_number_v0"] = self.inertial_number_v0
        out["test"]["tau_cyc"] = self.tau_cyc
        out["name"] = self.case_name
        out["checkpoint_every"] = self.checkpoint_every
        out["protocol"] = self.protocol
        return out

    @classmethod
    def from_resolved(cls, data: dict[str, Any], source: str | None = "config.json"
                      ) -> RunConfig:
        """Rebuild from :meth:`resolved` output (derived keys are dropped, values kept).

        ``source`` names the file in errors (give the run's ``config.json`` path). The memory
        check is skipped: the run exists already.
        """
        if not isinstance(data, dict):
            raise ConfigError(f"{_where(source)}expected a table of sections, got "
                              f"{type(data).__name__}")
        d = copy.deepcopy(_plain(data))
        derived = {"sample": ("d50", "target_from"), "test": ("inertial_number_v0", "tau_cyc")}
        for sec, keys in derived.items():
            if isinstance(d.get(sec), dict):
                for key in keys:
                    d[sec].pop(key, None)
        # shear_rate was resolved including rate_factor: keep it as given, factor 1
        test = d.get("test")
        if isinstance(test, dict) and test.get("shear_rate") is not None:
            test["rate_factor"] = 1.0
        for key in ("versions", "seed", "package", "store_format"):
            d.pop(key, None)
        return cls._build(d, source, check_memory=False)

    def to_toml(self) -> str:
        """The configuration as TOML text: the set values; ``None`` (auto) is omitted where it
        is the field's default and written ``"auto"`` where it is not (TOML has no null)."""
        doc: dict[str, Any] = {}
        if self.name:
            doc["name"] = self.name
        doc["checkpoint_every"] = self.checkpoint_every
        if self.protocol != "voidfabric":
            doc["protocol"] = self.protocol
        for sec, model in SECTIONS.items():
            fields = model.model_fields
            doc[sec] = {k: ("auto" if v is None else v)
                        for k, v in getattr(self, sec).model_dump().items()
                        if v is not None or fields[k].default is not None}
        return tomli_w.dumps(doc)
