"""Validated configuration of an undrained cyclic simple shear test, and its named presets.

A :class:`RunConfig` holds every parameter of a run in five sections plus two top-level values::

    [material]   young, poisson, density, friction, local_damping, viscous_damping
    [sample]     n_particles, r_min, r_max, seed, thickness, target_dr, ...
    [test]       csr, sigma_v0, shear_rate, inertial_number, liquefaction_threshold,
                 post_cycles, max_strain, max_cycles
    [records]    per_half_cycle_pre, per_half_cycle_post, snapshot_every_post
    [numerics]   dt, dt_safety, chunk_steps, threads
    name, checkpoint_every

Units are SI everywhere inside (m, kg, s, Pa); kPa and percent appear only in displays.
Values left as ``None`` ("auto") are resolved by :meth:`RunConfig.resolved`, whose dict is what
a run stores in its ``config.json``.

Defaults and their justification (METHOD.md section 1 leaves these to the practitioner):

* ``density`` 2650 kg/m^3 (quartz), ``friction`` 0.5 during shearing.
* ``local_damping`` 0.02: Cundall's non-viscous damping acts on the *fluctuating* velocity only;
  0.02 removes 2 % of the work of the unbalanced force per oscillation, enough to kill
  high-frequency ringing of the quasi-static pre-liquefaction phase but small against the
  collisional and frictional dissipation that governs post-liquefaction flow (values of 0.1-0.7
  used for static preparation would make the flow artificially viscous).
* ``viscous_damping`` 0.0 (no dashpot: the engine's contact-level viscous damping is off; the
  Hertz-Mindlin law of METHOD.md has none).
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
import dataclasses
import difflib
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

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
    "median_radius",
    "mean_radius",
]


# --------------------------------------------------------------------------------------------
# sections
# --------------------------------------------------------------------------------------------
@dataclass
class MaterialConfig:
    """Particle material and contact law parameters (SI)."""

    young: float = 70e9  #: Young's modulus E (Pa)
    poisson: float = 0.3  #: Poisson ratio nu (-)
    density: float = 2650.0  #: particle density rho (kg/m^3)
    friction: float = 0.5  #: inter-particle friction during shearing (-)
    local_damping: float = 0.02  #: Cundall local non-viscous damping during shearing (-)
    viscous_damping: float = 0.0  #: contact viscous damping ratio (-)


@dataclass
class SampleConfig:
    """The granular sample and its preparation (SI)."""

    n_particles: int = 4000  #: number of disks
    r_min: float = 0.15e-3  #: smallest radius (m); radii uniform by number in [r_min, r_max]
    r_max: float = 0.45e-3  #: largest radius (m)
    seed: int = 1  #: seed of the numpy Generator that makes the cloud
    thickness: float | None = None  #: out-of-plane thickness t (m); auto = mean diameter
    target_dr: float = 0.62  #: nominal relative density Dr (fraction, 0..1)
    name: str = "Dr62"  #: label of the sample (preset name or "custom")
    cloud_fraction: float = 0.45  #: solid area fraction of the initial loose cloud (-)
    consolidation_stress: float | None = None  #: isotropic stress (Pa); auto = test.sigma_v0
    stress_tolerance: float = 0.005  #: |sigma_ii/target - 1| allowed at consolidation (-)
    unbalanced_tolerance: float = 1e-3  #: unbalanced-force ratio for equilibrium (-)
    e_tolerance: float = 0.002  #: |e - e(Dr)| allowed after the friction search (-)
    emax_friction: float = 1.0  #: "very high" friction of the e_max compaction (-)
    emin_friction: float = 0.0  #: friction of the e_min compaction (-)
    prep_local_damping: float = 0.3  #: local damping during preparation only (-)
    prep_strain_rate: float | None = None  #: servo strain-rate cap (1/s); auto from I = 1e-2
    max_search_iterations: int = 14  #: friction evaluations of the density search
    servo_gain: float | None = None  #: servo strain rate (1/s) per unit relative stress error;
    #: None = prep_strain_rate (full rate only at 100 % error)


@dataclass
class TestConfig:
    """The undrained cyclic simple shear loading (SI)."""

    __test__ = False  # not a pytest test class

    csr: float = 0.25  #: cyclic stress ratio tau_cyc / sigma'_v0 (-)
    sigma_v0: float = 100e3  #: initial vertical effective stress (Pa)
    shear_rate: float | None = None  #: |gamma_dot| (1/s); auto from inertial_number
    inertial_number: float = 1e-3  #: I = gamma_dot d50 sqrt(rho/p) at p = sigma_v0 (-)
    rate_factor: float = 1.0  #: multiplies the shear rate (rate-sensitivity studies) (-)
    liquefaction_threshold: float = 0.5e3  #: initial liquefaction when sigma'_v < this (Pa)
    post_cycles: int = 10  #: stop after this many cycles after initial liquefaction
    max_strain: float = 1.0  #: stop when |gamma| reaches this (-)
    max_cycles: int = 200  #: stop after this many loading cycles (-)


@dataclass
class RecordsConfig:
    """What is recorded, and how often."""

    per_half_cycle_pre: int = 30  #: records per half cycle before liquefaction (>= 1)
    per_half_cycle_post: int = 60  #: records per half cycle after liquefaction (>= 50)
    snapshot_every_post: int = 15  #: after liquefaction, a snapshot every this many records
    liquefaction_checks_per_half_cycle: int = 64  #: sigma'_v checks per half cycle before liq.


@dataclass
class NumericsConfig:
    """Time integration and compute settings."""

    dt: float | None = None  #: fixed timestep (s); None = automatic from contact stiffness
    dt_safety: float = 0.3  #: fraction of the critical timestep used when automatic (-)
    chunk_steps: int = 2000  #: most steps per engine call between checks (-)
    threads: int | None = None  #: numba threads; None = engine default


SECTIONS: dict[str, type] = {
    "material": MaterialConfig,
    "sample": SampleConfig,
    "test": TestConfig,
    "records": RecordsConfig,
    "numerics": NumericsConfig,
}
TOP_LEVEL = ("name", "checkpoint_every")

#: the study's three samples (METHOD.md Table 1): name -> nominal Dr (fraction)
SAMPLES: dict[str, float] = {"Dr46": 0.46, "Dr62": 0.62, "Dr74": 0.74}
#: the study's nine loading cases: sample -> CSRs
CASES: dict[str, tuple[float, ...]] = {
    "Dr46": (0.16, 0.18, 0.20),
    "Dr62": (0.22, 0.25, 0.28),
    "Dr74": (0.30, 0.35, 0.40),
}
#: the ``--quick`` case: a small sample (300 disks, Dr 50 %) at CSR 0.22 that liquefies by
#: cyclic mobility within a few cycles (looser samples of this size flow at the first loading).
#: Its preparation tolerances are relaxed (e 0.004, unbalanced force 5e-3) for speed
QUICK: dict[str, Any] = {
    "name": "quick",
    "sample.name": "quick",
    "sample.n_particles": 300,
    "sample.target_dr": 0.50,
    "sample.seed": 7,
    "sample.unbalanced_tolerance": 5e-3,
    "sample.e_tolerance": 0.004,
    "sample.max_search_iterations": 8,
    "test.csr": 0.22,
    "test.post_cycles": 1,
    "test.max_strain": 0.2,
    "test.max_cycles": 40,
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


# --------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------
def _where(source: str | None) -> str:
    return f"{source}: " if source else ""


def _check_type(source: str | None, key: str, value: Any, ftype: Any) -> Any:
    """Coerce ``value`` to the declared field type or raise a one-line ConfigError."""
    t = str(ftype)
    optional = "None" in t
    if value is None:
        if optional:
            return None
        raise ConfigError(f"{_where(source)}{key} = None: a value is required")
    if "int" in t and "float" not in t:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or (
            isinstance(value, float) and not value.is_integer()
        ):
            raise ConfigError(f"{_where(source)}{key} = {value!r}: expected an integer")
        return int(value)
    if "float" in t:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            if isinstance(value, str) and value.lower() == "auto" and optional:
                return None
            raise ConfigError(f"{_where(source)}{key} = {value!r}: expected a number")
        v = float(value)
        if not math.isfinite(v):
            raise ConfigError(f"{_where(source)}{key} = {value!r}: must be finite")
        return v
    if "str" in t:
        if not isinstance(value, str):
            raise ConfigError(f"{_where(source)}{key} = {value!r}: expected a string")
        return value
    return value


def _suggest(name: str, options: list[str]) -> str:
    close = difflib.get_close_matches(name, options, n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


# --------------------------------------------------------------------------------------------
# the run configuration
# --------------------------------------------------------------------------------------------
@dataclass
class RunConfig:
    """The complete, validated configuration of one test (see the module docstring)."""

    material: MaterialConfig = field(default_factory=MaterialConfig)
    sample: SampleConfig = field(default_factory=SampleConfig)
    test: TestConfig = field(default_factory=TestConfig)
    records: RecordsConfig = field(default_factory=RecordsConfig)
    numerics: NumericsConfig = field(default_factory=NumericsConfig)
    name: str | None = None  #: case name (folder name under runs/); auto from sample and CSR
    checkpoint_every: float = 300.0  #: wall-clock seconds between checkpoints (s)
    source: str | None = field(default=None, compare=False, repr=False)

    # ---- construction ------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str | None = None) -> RunConfig:
        """Build and validate from a nested dict (the TOML layout); ``source`` names the file."""
        cfg = cls(source=source)
        cfg._apply_nested(data, source)
        cfg.validate()
        return cfg

    @classmethod
    def from_toml(cls, path: str | Path, **overrides: Any) -> RunConfig:
        """Read a TOML file (sections as in the module docstring), then apply ``overrides``.

        A ``preset = "Dr62"`` top-level key (or ``sample.name``) starts from that sample's preset.
        """
        p = Path(path)
        try:
            text = p.read_text()
        except FileNotFoundError:
            raise ConfigError(f"{p}: no such configuration file") from None
        except OSError as exc:
            raise ConfigError(f"{p}: cannot read ({exc.strerror})") from None
        try:
            data = _toml.loads(text)
        except _toml.TOMLDecodeError as exc:
            raise ConfigError(f"{p}: not valid TOML ({exc})") from None
        data = dict(data)
        preset = data.pop("preset", None)
        if preset is not None:
            if preset not in SAMPLES and preset != "quick":
                raise ConfigError(
                    f"{p}: preset = {preset!r}: unknown"
                    f"{_suggest(str(preset), [*SAMPLES, 'quick'])}; "
                    f"choose one of {', '.join([*SAMPLES, 'quick'])}"
                )
            cfg = cls.from_preset(sample=preset if preset != "quick" else None,
                                  quick=preset == "quick")
        else:
            cfg = cls()
        cfg.source = str(p)
        cfg._apply_nested(data, str(p))
        cfg.validate()
        if overrides:
            cfg = cfg.with_overrides(**overrides)
        return cfg

    @classmethod
    def from_preset(
        cls,
        sample: str | None = None,
        csr: float | None = None,
        *,
        quick: bool = False,
        **overrides: Any,
    ) -> RunConfig:
        """A study case (METHOD.md Table 1) or the quick case, with ``overrides``.

        ``sample`` is one of ``Dr46``, ``Dr62``, ``Dr74`` (None = Dr62 or, with ``quick``, the
        quick sample); ``csr`` defaults to the sample's middle CSR (0.18, 0.25, 0.35).
        ``overrides`` are dotted keys (``"test.post_cycles"``) or short names (``particles``,
        ``post_cycles``, ``seed``, ``csr``...), given as ``**{"test.csr": 0.3}`` or keywords.
        """
        cfg = cls()
        if quick:
            cfg._apply_flat(QUICK, "--quick")
        if sample is not None or not quick:
            sname = sample or "Dr62"
            if sname not in SAMPLES:
                raise ConfigError(
                    f"sample = {sname!r}: unknown{_suggest(sname, list(SAMPLES))}; "
                    f"choose one of {', '.join(SAMPLES)}"
                )
            cfg.sample.name = sname
            cfg.sample.target_dr = SAMPLES[sname]
            if not quick:
                cfg.test.csr = CASES[sname][1]
        if csr is not None:
            cfg._apply_flat({"test.csr": csr}, None)
        cfg._apply_flat(overrides, None)
        cfg.validate()
        return cfg

    def with_overrides(self, **overrides: Any) -> RunConfig:
        """A validated copy with dotted-key or short-name overrides applied (None = keep)."""
        cfg = copy.deepcopy(self)
        cfg._apply_flat(overrides, None)
        cfg.validate()
        return cfg

    # ---- application of values ----------------------------------------------------------
    def _set(self, dotted: str, value: Any, source: str | None) -> None:
        parts = dotted.split(".")
        if len(parts) == 1:
            key = parts[0]
            if key in ALIASES:
                self._set(ALIASES[key], value, source)
                return
            if key not in TOP_LEVEL:
                opts = [*TOP_LEVEL, *SECTIONS, *ALIASES]
                raise ConfigError(f"{_where(source)}unknown key {key!r}{_suggest(key, opts)}")
            ftype = {f.name: f.type for f in fields(self)}[key]
            setattr(self, key, _check_type(source, key, value, ftype))
            return
        if len(parts) != 2 or parts[0] not in SECTIONS:
            sec = parts[0]
            raise ConfigError(
                f"{_where(source)}unknown section {sec!r} in {dotted!r}"
                f"{_suggest(sec, list(SECTIONS))}"
            )
        sec, key = parts
        obj = getattr(self, sec)
        ftypes = {f.name: f.type for f in fields(obj)}
        if key not in ftypes:
            raise ConfigError(
                f"{_where(source)}unknown key {dotted!r}"
                f"{_suggest(dotted, [f'{sec}.{k}' for k in ftypes])}"
            )
        setattr(obj, key, _check_type(source, dotted, value, ftypes[key]))

    def _apply_nested(self, data: dict[str, Any], source: str | None) -> None:
        for key, value in data.items():
            if key in SECTIONS:
                if not isinstance(value, dict):
                    raise ConfigError(f"{_where(source)}[{key}] must be a table, got {value!r}")
                for sub, v in value.items():
                    if isinstance(v, dict):
                        raise ConfigError(f"{_where(source)}unknown table [{key}.{sub}]")
                    self._set(f"{key}.{sub}", v, source)
            elif isinstance(value, dict):
                raise ConfigError(
                    f"{_where(source)}unknown section [{key}]{_suggest(key, list(SECTIONS))}"
                )
            else:
                self._set(key, value, source)

    def _apply_flat(self, data: dict[str, Any], source: str | None) -> None:
        for key, value in data.items():
            if value is None:
                continue
            self._set(key.replace("__", "."), value, source)

    # ---- validation ------------------------------------------------------------------------
    def validate(self) -> RunConfig:
        """Check ranges and combinations; raise ConfigError naming file, field and value."""
        src = self.source
        m, s, t, r, n = self.material, self.sample, self.test, self.records, self.numerics

        def bad(key: str, value: Any, why: str) -> None:
            raise ConfigError(f"{_where(src)}{key} = {value!r}: {why}")

        def positive(key: str, value: float | None) -> None:
            if value is not None and not value > 0:
                bad(key, value, "must be > 0")

        def nonneg(key: str, value: float) -> None:
            if value < 0:
                bad(key, value, "must be >= 0")

        def fraction(key: str, value: float, closed_high: bool = False) -> None:
            if value < 0 or value > 1 or (value == 1 and not closed_high):
                bad(key, value, "must be in [0, 1" + ("]" if closed_high else ")"))

        positive("material.young", m.young)
        if not -1.0 < m.poisson < 0.5:
            bad("material.poisson", m.poisson, "must be in (-1, 0.5)")
        positive("material.density", m.density)
        nonneg("material.friction", m.friction)
        fraction("material.local_damping", m.local_damping)
        nonneg("material.viscous_damping", m.viscous_damping)

        if s.n_particles < 2:
            bad("sample.n_particles", s.n_particles, "must be >= 2")
        positive("sample.r_min", s.r_min)
        positive("sample.r_max", s.r_max)
        if s.r_min > s.r_max:
            raise ConfigError(
                f"{_where(src)}sample.r_min = {s.r_min!r} > sample.r_max = {s.r_max!r}: "
                "the smallest radius must not exceed the largest"
            )
        if s.seed < 0:
            bad("sample.seed", s.seed, "must be >= 0")
        positive("sample.thickness", s.thickness)
        fraction("sample.target_dr", s.target_dr, closed_high=True)
        if not 0 < s.cloud_fraction <= 0.5:
            bad("sample.cloud_fraction", s.cloud_fraction, "must be in (0, 0.5]")
        positive("sample.consolidation_stress", s.consolidation_stress)
        if not 0 < s.stress_tolerance <= 0.05:
            bad("sample.stress_tolerance", s.stress_tolerance, "must be in (0, 0.05]")
        if not 0 < s.unbalanced_tolerance < 1:
            bad("sample.unbalanced_tolerance", s.unbalanced_tolerance, "must be in (0, 1)")
        if not 0 < s.e_tolerance < 0.1:
            bad("sample.e_tolerance", s.e_tolerance, "must be in (0, 0.1)")
        nonneg("sample.emin_friction", s.emin_friction)
        if s.emax_friction <= s.emin_friction:
            raise ConfigError(
                f"{_where(src)}sample.emax_friction = {s.emax_friction!r} <= "
                f"sample.emin_friction = {s.emin_friction!r}: the loosest state needs the "
                "higher friction"
            )
        fraction("sample.prep_local_damping", s.prep_local_damping)
        positive("sample.prep_strain_rate", s.prep_strain_rate)
        positive("sample.servo_gain", s.servo_gain)
        if s.max_search_iterations < 2:
            bad("sample.max_search_iterations", s.max_search_iterations, "must be >= 2")

        if not 0 < t.csr < 1:
            bad("test.csr", t.csr, "must be in (0, 1): tau_cyc = CSR sigma'_v0 must stay below "
                "the initial vertical stress")
        positive("test.sigma_v0", t.sigma_v0)
        positive("test.shear_rate", t.shear_rate)
        if not 0 < t.inertial_number <= 0.1:
            bad("test.inertial_number", t.inertial_number, "must be in (0, 0.1]")
        positive("test.rate_factor", t.rate_factor)
        positive("test.liquefaction_threshold", t.liquefaction_threshold)
        if t.liquefaction_threshold >= t.sigma_v0:
            raise ConfigError(
                f"{_where(src)}test.liquefaction_threshold = {t.liquefaction_threshold!r} >= "
                f"test.sigma_v0 = {t.sigma_v0!r}: the sample would start liquefied"
            )
        if t.post_cycles < 0:
            bad("test.post_cycles", t.post_cycles, "must be >= 0")
        positive("test.max_strain", t.max_strain)
        if t.max_cycles < 1:
            bad("test.max_cycles", t.max_cycles, "must be >= 1")

        if r.per_half_cycle_pre < 1:
            bad("records.per_half_cycle_pre", r.per_half_cycle_pre, "must be >= 1")
        if r.per_half_cycle_post < 50:
            bad("records.per_half_cycle_post", r.per_half_cycle_post,
                "must be >= 50 (METHOD.md: resolve each post-liquefaction half cycle)")
        if r.snapshot_every_post < 1:
            bad("records.snapshot_every_post", r.snapshot_every_post, "must be >= 1")
        if r.liquefaction_checks_per_half_cycle < r.per_half_cycle_pre:
            bad("records.liquefaction_checks_per_half_cycle",
                r.liquefaction_checks_per_half_cycle,
                f"must be >= records.per_half_cycle_pre = {r.per_half_cycle_pre}")

        positive("numerics.dt", n.dt)
        if not 0 < n.dt_safety <= 1:
            bad("numerics.dt_safety", n.dt_safety, "must be in (0, 1]")
        if n.chunk_steps < 1:
            bad("numerics.chunk_steps", n.chunk_steps, "must be >= 1")
        if n.threads is not None and n.threads < 1:
            bad("numerics.threads", n.threads, "must be >= 1")
        if not self.checkpoint_every > 0:
            bad("checkpoint_every", self.checkpoint_every, "must be > 0 seconds")
        if self.name is not None and (not self.name or "/" in self.name or self.name[0] == "."):
            bad("name", self.name, "must be a plain folder name")
        return self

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
    def prep_strain_rate(self) -> float:
        """Strain-rate cap of the consolidation servo (1/s)."""
        s = self.sample.prep_strain_rate
        if s is not None:
            return s
        return 1e-2 / (self.d50 * math.sqrt(self.material.density / self.consolidation_stress))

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

    def sample_key(self) -> dict[str, Any]:
        """Parameters that determine the cloud and e_max/e_min (cache key, JSON-able)."""
        s, m = self.sample, self.material
        return {
            "n_particles": s.n_particles, "r_min": s.r_min, "r_max": s.r_max, "seed": s.seed,
            "thickness": self.thickness, "cloud_fraction": s.cloud_fraction,
            "stress": self.consolidation_stress, "stress_tolerance": s.stress_tolerance,
            "unbalanced_tolerance": s.unbalanced_tolerance,
            "young": m.young, "poisson": m.poisson, "density": m.density,
            "viscous_damping": m.viscous_damping, "prep_local_damping": s.prep_local_damping,
            "prep_strain_rate": self.prep_strain_rate, "servo_gain": s.servo_gain,
            "chunk_steps": self.numerics.chunk_steps,
            "emax_friction": s.emax_friction, "emin_friction": s.emin_friction,
            "dt": self.numerics.dt, "dt_safety": self.numerics.dt_safety,
        }

    def prepared_key(self) -> dict[str, Any]:
        """Parameters that determine the prepared sample (cache key, JSON-able)."""
        key = self.sample_key()
        key.update(
            target_dr=self.sample.target_dr, e_tolerance=self.sample.e_tolerance,
            max_search_iterations=self.sample.max_search_iterations,
            friction=self.material.friction, local_damping=self.material.local_damping,
        )
        return key

    def resolved(self) -> dict[str, Any]:
        """Every parameter with the automatic ones filled in (JSON-able, SI units)."""
        out: dict[str, Any] = {}
        for sec in SECTIONS:
            out[sec] = dataclasses.asdict(getattr(self, sec))
        out["sample"]["thickness"] = self.thickness
        out["sample"]["consolidation_stress"] = self.consolidation_stress
        out["sample"]["prep_strain_rate"] = self.prep_strain_rate
        out["sample"]["d50"] = self.d50
        out["test"]["shear_rate"] = self.shear_rate
        out["test"]["inertial_number_v0"] = self.inertial_number_v0
        out["test"]["tau_cyc"] = self.tau_cyc
        out["name"] = self.case_name
        out["checkpoint_every"] = self.checkpoint_every
        return out

    @classmethod
    def from_resolved(cls, data: dict[str, Any]) -> RunConfig:
        """Rebuild from :meth:`resolved` output (derived keys are dropped, values kept)."""
        d = copy.deepcopy(data)
        for key in ("d50",):
            d.get("sample", {}).pop(key, None)
        for key in ("inertial_number_v0", "tau_cyc"):
            d.get("test", {}).pop(key, None)
        # shear_rate was resolved including rate_factor: keep it as given, factor 1
        if "test" in d and d["test"].get("shear_rate") is not None:
            d["test"]["rate_factor"] = 1.0
        for key in ("versions", "seed", "package", "store_format"):
            d.pop(key, None)
        return cls.from_dict(d, source="config.json")

    def to_toml(self) -> str:
        """The configuration as TOML text (only set values; ``None`` = auto is omitted)."""
        lines: list[str] = []
        if self.name:
            lines.append(f'name = "{self.name}"')
        lines.append(f"checkpoint_every = {self.checkpoint_every!r}")
        for sec in SECTIONS:
            lines.append(f"\n[{sec}]")
            for k, v in dataclasses.asdict(getattr(self, sec)).items():
                if v is None:
                    continue
                lines.append(f'{k} = "{v}"' if isinstance(v, str) else f"{k} = {v!r}")
        return "\n".join(lines) + "\n"
