"""Undrained (constant-volume) cyclic simple shear (METHOD.md section 2, steps 2-4).

Loading. The cell deforms under L = [[0, d gamma_dot], [0, 0]] (d = +1 or -1), which keeps its
area constant (the undrained condition). Starting with d = +1, the direction reverses each time
tau reaches +tau_cyc (while d = +1) or -tau_cyc (while d = -1), tau_cyc = CSR sigma'_v0. The
reversal uses the engine's per-step stop condition, so it happens after the first step at which
tau crossed the threshold: the overshoot is at most one step's stress increment,
|tau - tau_cyc| <= max |d tau / d step|, i.e. a strain overshoot of at most gamma_dot dt.

Counting.
* ``half_cycle``: number of reversals so far (half cycle k runs from reversal k to k+1).
* ``cycle``: 1-based index of the current loading cycle 0 -> +tau_cyc -> -tau_cyc -> 0. A cycle
  ends when, after the reversal at -tau_cyc, tau rises through 0 (also a per-step stop condition).
* Initial liquefaction: the first check at which sigma'_v = sigma_yy < ``liquefaction_threshold``
  (0.5 kPa). Before it, sigma'_v is checked ``liquefaction_checks_per_half_cycle`` times per
  half cycle (spacing from the previous half cycle's length), so the detection lags the true
  crossing by at most that spacing.
* ``post_cycle`` = cycle - (cycle of initial liquefaction): 0 in the cycle where it happened,
  1 in the first full cycle after it, ...; -1 before liquefaction.

Stop: when ``post_cycles`` cycles after the liquefaction cycle are complete (at that cycle end),
when |gamma| >= ``max_strain``, or when cycle ``max_cycles`` ends, whichever comes first.

Records (one row of the series each): the consolidated state; every reversal, cycle end and the
initial liquefaction; and in between, records every k steps, k = (steps of the previous half
cycle) / n with n = ``records.per_half_cycle_pre`` before liquefaction and
1.2 x ``records.per_half_cycle_post`` after (the 20 % margin keeps >= the requested number when a
half cycle is shorter than the previous one; as the post-liquefaction amplitude grows, the
spacing adapts at each reversal). Strain is proportional to steps at a constant rate, so this is a
spacing by strain increment. E_d, A_d, Theta_d come from :func:`voidfabric.fabric.describe` at
every record.

Snapshots (with contacts and forces): the consolidated state, each cycle end before liquefaction,
every reversal, the initial liquefaction, every ``records.snapshot_every_post`` spacing records
after it, and the final state.

Strain: gamma = H_xy / H_yy - (its value when shearing began), H the engine's physical cell
(integrated from dH/dt = L H, never re-mapped: the engine's internal cell flips do not touch it).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..config import RunConfig
from . import _engine as eng

__all__ = ["ShearState", "ShearLoop"]


@dataclass
class ShearState:
    """The protocol's bookkeeping; with the engine state it determines the continuation."""

    direction: int = 1
    target: str = "peak"  # "peak" (reversal at +-tau_cyc) or "zero" (cycle end, tau up through 0)
    cycle: int = 1
    half_cycle: int = 0
    liquefied: bool = False
    cycle_liq: int = -1
    gamma: float = 0.0
    gamma0: float = 0.0  # H_xy / H_yy when shearing began
    t0: float = 0.0  # engine time at the start of shearing (s)
    step0: int = 0  # engine step at the start of shearing
    t_last: float = 0.0  # engine time at the last gamma update (s)
    half_start_step: int = 0
    prev_half_steps: int = 0
    record_every: int = 250
    check_every: int = 25
    next_record: int = 0
    next_check: int = 0
    post_records: int = 0  # spacing records since liquefaction
    records: int = 0  # rows written
    done: bool = False
    stop_reason: str = ""
    max_abs_overshoot: float = 0.0  # largest |tau| - tau_cyc at a reversal (Pa)
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able copy."""
        return asdict(self)

    @property
    def post_cycle(self) -> int:
        """cycle - cycle of initial liquefaction; -1 before liquefaction."""
        return self.cycle - self.cycle_liq if self.liquefied else -1


Sink = Callable[[str, dict[str, Any]], None]


class ShearLoop:
    """Drives a Simulation through the cyclic test, emitting records, snapshots and events.

    ``sink(kind, payload)`` receives ``("record", row)``, ``("snapshot", {...})`` and
    ``("event", {...})`` in order; the caller writes them to the run store.
    """

    def __init__(self, cfg: RunConfig, sim: Any, state: ShearState | None, sink: Sink) -> None:
        self.cfg = cfg
        self.sim = sim
        self.sink = sink
        self.rate = cfg.shear_rate
        self.tau_cyc = cfg.tau_cyc
        self.d50 = cfg.d50
        self.rho = cfg.material.density
        self.last_meas: eng.Meas | None = None
        if state is None:
            state = ShearState()
            state.t0 = state.t_last = float(sim.time)
            H0 = sim.H
            state.gamma0 = float(H0[0, 1] / H0[1, 1])
            state.step0 = state.half_start_step = int(sim.step_count)
            n0 = max(1, cfg.numerics.chunk_steps // 8)
            state.record_every = n0
            state.check_every = max(1, n0 // 10)
            state.next_record = state.step0 + state.record_every
            state.next_check = state.step0 + state.check_every
            self.state = state
            self._set_L()
            self._record("consolidated", phase="consolidated", snapshot=True)
        else:
            self.state = state
            self._set_L()

    # ---- helpers ---------------------------------------------------------------------------
    def _set_L(self) -> None:
        L = np.zeros((2, 2))
        L[0, 1] = self.state.direction * self.rate
        self.sim.L = L

    def _update_gamma(self) -> None:
        st = self.state
        H = self.sim.H
        st.gamma = float(H[0, 1] / H[1, 1]) - st.gamma0
        st.t_last = float(self.sim.time)

    def _row(self, meas: eng.Meas, reason: str, phase: str) -> dict[str, Any]:
        from ..fabric import describe

        sim, st = self.sim, self.state
        snap = sim.to_snapshot()
        try:
            d = describe(snap)
            e_d, a_d, th = float(d.E_d), float(d.A_d), float(d.Theta_d)
        except Exception as exc:  # noqa: BLE001 - a failed tessellation must not kill the run
            e_d = a_d = th = math.nan
            st.extra.setdefault("describe_failures", []).append(
                {"step": int(sim.step_count), "error": str(exc)[:200]})
        p = meas.p
        inertial = (self.rate * self.d50 * math.sqrt(self.rho / p)) if p > 0 else math.inf
        H = np.asarray(sim.H, dtype=float)
        row = {
            "t": float(sim.time) - st.t0, "step": int(sim.step_count), "phase": phase,
            "gamma": st.gamma, "gamma_dot": st.direction * self.rate, "tau": meas.tau,
            "sigma_xx": meas.sxx, "sigma_yy": meas.syy, "sigma_xy": meas.sxy, "p": p,
            "Z": meas.Z, "Z_no_rattlers": meas.Z_nr, "n_contacts": meas.n_contacts,
            "E_d": e_d, "A_d": a_d, "Theta_d": th, "void_ratio": snap.void_ratio,
            "inertial_number": inertial, "unbalanced_force": meas.unbalanced,
            "kinetic_energy": meas.kinetic, "elastic_energy": meas.elastic,
            "dt": float(sim.dt), "H_xx": H[0, 0], "H_xy": H[0, 1], "H_yx": H[1, 0],
            "H_yy": H[1, 1], "cycle": st.cycle, "post_cycle": st.post_cycle,
            "half_cycle": st.half_cycle, "direction": st.direction,
            "liquefied": int(st.liquefied), "reason": reason,
        }
        self._snap_cache = snap
        return row

    def _record(self, reason: str, *, phase: str = "shear", snapshot: bool = False,
                meas: eng.Meas | None = None) -> dict[str, Any]:
        if meas is None:
            meas = eng.measure(self.sim)
        self.last_meas = meas
        row = self._row(meas, reason, phase)
        index = self.state.records
        self.sink("record", row)
        self.state.records += 1
        if snapshot:
            self.sink("snapshot", {"snapshot": self._snap_cache, "step": row["step"],
                                   "t": row["t"], "gamma": row["gamma"], "reason": reason,
                                   "record": index})
        self._last_row = row
        return row

    def _event(self, kind: str, row: dict[str, Any]) -> None:
        ev = {"kind": kind, "step": row["step"], "t": row["t"], "gamma": row["gamma"],
              "tau": row["tau"], "sigma_yy": row["sigma_yy"], "cycle": row["cycle"],
              "post_cycle": row["post_cycle"], "half_cycle": row["half_cycle"],
              "record": self.state.records - 1}
        if kind == "reversal":
            ev["direction_after"] = self.state.direction
        self.sink("event", ev)

    def _spacing(self) -> None:
        """Record / check spacing from the previous half cycle's length (steps)."""
        st, r = self.state, self.cfg.records
        n = st.prev_half_steps
        if st.liquefied:
            st.record_every = max(1, int(n / math.ceil(1.2 * r.per_half_cycle_post)))
            st.check_every = st.record_every
        else:
            st.record_every = max(1, int(n / r.per_half_cycle_pre))
            st.check_every = max(1, int(n / r.liquefaction_checks_per_half_cycle))

    def _stop(self, reason: str) -> None:
        self.state.done = True
        self.state.stop_reason = reason

    # ---- events ------------------------------------------------------------------------------
    def _on_reversal(self, meas: eng.Meas) -> None:
        st = self.state
        st.max_abs_overshoot = max(st.max_abs_overshoot, abs(meas.tau) - self.tau_cyc)
        step = int(self.sim.step_count)
        half_steps = step - st.half_start_step
        if st.half_cycle == 0:
            half_steps *= 2  # the first "half cycle" runs from 0 to +tau_cyc only
        st.prev_half_steps = max(1, half_steps)
        st.half_start_step = step
        st.direction = -st.direction
        st.half_cycle += 1
        st.target = "zero" if st.direction > 0 else "peak"
        # the record is taken after the flip: it opens the new half cycle
        row = self._record("reversal", snapshot=True, meas=meas)
        self._event("reversal", row)
        self._set_L()
        self._spacing()
        st.next_record = step + st.record_every
        st.next_check = step + st.check_every

    def _on_cycle_end(self, meas: eng.Meas) -> None:
        st = self.state
        st.cycle += 1
        st.target = "peak"
        self._record("cycle_end", snapshot=not st.liquefied, meas=meas)
        if st.liquefied and st.post_cycle > self.cfg.test.post_cycles:
            self._stop("post_cycles")
        elif st.cycle > self.cfg.test.max_cycles:
            self._stop("max_cycles")

    def _on_liquefaction(self, meas: eng.Meas) -> None:
        st = self.state
        st.liquefied = True
        st.cycle_liq = st.cycle
        row = self._record("liquefaction", snapshot=True, meas=meas)
        self._event("initial_liquefaction", row)
        self._spacing()
        step = int(self.sim.step_count)
        st.next_record = step + st.record_every
        st.next_check = st.next_record
        if self.cfg.test.post_cycles == 0:
            self._stop("post_cycles")

    # ---- the loop ------------------------------------------------------------------------------
    def advance(self, max_steps: int | None = None) -> int:
        """One segment: run to the next scheduled point or event; handle it. Returns steps."""
        st, sim, cfg = self.state, self.sim, self.cfg
        if st.done:
            return 0
        step = int(sim.step_count)
        n = min(st.next_record - step, cfg.numerics.chunk_steps)
        if not st.liquefied:
            n = min(n, st.next_check - step)
        # do not run far past the strain limit
        dgam = self.rate * float(sim.dt)
        if dgam > 0:
            left = cfg.test.max_strain - abs(st.gamma)
            n = min(n, max(1, int(math.ceil(left / dgam))))
        if max_steps is not None:
            n = min(n, max_steps)
        n = max(1, n)
        if st.target == "peak":
            thr, sense = st.direction * self.tau_cyc, st.direction
        else:
            thr, sense = 0.0, +1
        done = int(sim.run(n, stop_when=eng.stop_tau(thr, sense)))
        self._update_gamma()
        meas = eng.measure(sim)
        self.last_meas = meas
        step = int(sim.step_count)
        reached = eng.tau_reached(meas, thr, sense)
        if reached:
            if st.target == "peak":
                self._on_reversal(meas)
            else:
                self._on_cycle_end(meas)
        if not st.done and not st.liquefied and meas.syy < cfg.test.liquefaction_threshold:
            self._on_liquefaction(meas)
        if st.done:
            return done
        if abs(st.gamma) >= cfg.test.max_strain:
            self._record("max_strain", snapshot=False, meas=meas)
            self._stop("max_strain")
            return done
        if step >= st.next_record:
            self._record("spacing", meas=meas, snapshot=st.liquefied and (
                (st.post_records + 1) % cfg.records.snapshot_every_post == 0))
            if st.liquefied:
                st.post_records += 1
            st.next_record = step + st.record_every
        if step >= st.next_check:
            st.next_check = step + st.check_every
        return done

    def finish(self) -> None:
        """Final snapshot of the stopped test."""
        row = self._last_row if hasattr(self, "_last_row") else None
        meas = eng.measure(self.sim)
        if row is None or row["step"] != int(self.sim.step_count):
            row = self._record("final", meas=meas, snapshot=True)
        else:
            self.sink("snapshot", {"snapshot": self.sim.to_snapshot(), "step": row["step"],
                                   "t": row["t"], "gamma": row["gamma"], "reason": "final",
                                   "record": self.state.records - 1})
