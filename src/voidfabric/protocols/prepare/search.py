"""The density search: the preparation friction that gives the target void ratio.

The consolidated void ratio e(mu) grows with the preparation friction mu from e_min to e_max.
The search works in s = sqrt((mu - mu_min) / (mu_max - mu_min)) on the bracket [0, 1]; each
point is the inverse of the shape model :func:`shape_curve` fitted to the evaluations so far
(:func:`_model_point`), or, when that falls within 5 % of a bracket end, the Illinois variant of
regula falsi (:func:`_next_point`, else bisection). See the package docstring, step 4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ...config import RunConfig
from ...dem import Simulation
from .errors import PreparationError
from .stages import _Stages

__all__ = ["SHAPE_RANGE", "SearchState", "fit_shape", "shape_curve", "shape_inverse"]


@dataclass(frozen=True)
class SearchState:
    """The density search between two evaluations (the progress file holds :meth:`to_dict`).

    ``a``, ``b``: the bracket in s (the square root of the normalised friction, [0, 1] at the
    start); ``fa``, ``fb``: the residuals e - e_target at its ends (void ratio, -; fa below
    zero, fb above, unless an end is the target already); ``kept``: the end the last step kept
    (+1: b, -1: a, 0: none yet; the Illinois rule halves the kept end's residual when the same
    end is kept twice); ``iteration``: evaluations so far; ``converged``, ``finished``: the
    search's outcome; ``best_error``, ``best_friction``: the smallest |e - e_target| so far and
    its friction (None before the first evaluation); ``history``: the points of the curve
    ({"friction", "void_ratio", "s"}, the two limits first); ``end``: the bracket end (0 or 1)
    whose limit is within the tolerance of the target (then the one point evaluated), else
    None.
    """

    a: float
    fa: float
    b: float
    fb: float
    kept: int
    iteration: int
    converged: bool
    finished: bool
    best_error: float | None
    best_friction: float | None
    history: tuple[dict[str, float], ...]
    end: float | None = None

    @classmethod
    def start(cls, e_min: float, e_max: float, e_target: float, mu_lo: float, mu_hi: float,
              tol: float) -> SearchState:
        """The bracket [0, 1] of the limits e_min (friction ``mu_lo``) and e_max (``mu_hi``)."""
        fa, fb = e_min - e_target, e_max - e_target
        end = None
        if abs(fa) <= tol or abs(fb) <= tol:  # an end of the bracket is the target already
            end = 0.0 if abs(fa) <= abs(fb) else 1.0
        return cls(a=0.0, fa=fa, b=1.0, fb=fb, kept=0, iteration=0, converged=False,
                   finished=False, best_error=None, best_friction=None,
                   history=({"friction": mu_lo, "void_ratio": e_min, "s": 0.0},
                            {"friction": mu_hi, "void_ratio": e_max, "s": 1.0}),
                   end=end)

    def to_dict(self) -> dict[str, Any]:
        """The progress file's form: the fields in order, ``end`` only when set."""
        out: dict[str, Any] = {
            "a": self.a, "fa": self.fa, "b": self.b, "fb": self.fb, "kept": self.kept,
            "iteration": self.iteration, "converged": self.converged,
            "finished": self.finished, "best_error": self.best_error,
            "best_friction": self.best_friction, "history": list(self.history)}
        if self.end is not None:
            out["end"] = self.end
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SearchState:
        """The state saved by :meth:`to_dict` (values as they were read)."""
        return cls(a=data["a"], fa=data["fa"], b=data["b"], fb=data["fb"], kept=data["kept"],
                   iteration=data["iteration"], converged=data["converged"],
                   finished=data["finished"], best_error=data["best_error"],
                   best_friction=data["best_friction"], history=tuple(data["history"]),
                   end=data.get("end"))

    def evaluated(self, x: float, mu: float, e: float, f: float, tol: float) -> SearchState:
        """The state after the evaluation at s = ``x`` (friction ``mu``) gave the void ratio
        ``e`` with the residual ``f``: converged within ``tol`` or at the end already at the
        target, else the bracket narrowed (Illinois)."""
        st = replace(self, iteration=self.iteration + 1)
        if st.end is None:
            st = replace(st, history=(*st.history, {"friction": mu, "void_ratio": e, "s": x}))
        if st.best_error is None or abs(f) < st.best_error:
            st = replace(st, best_error=abs(f), best_friction=mu)
        if abs(f) <= tol or st.end is not None:
            return replace(st, converged=True, finished=True)
        if f < 0:
            fb = st.fb * 0.5 if st.kept == +1 else st.fb
            return replace(st, a=x, fa=f, fb=fb, kept=+1)
        fa = st.fa * 0.5 if st.kept == -1 else st.fa
        return replace(st, b=x, fb=f, fa=fa, kept=-1)


def _next_point(sr: SearchState) -> float:
    """The Illinois point: the secant through the bracket ends, kept 5 % of the bracket
    inside it (else the midpoint)."""
    a, fa, b, fb = sr.a, sr.fa, sr.b, sr.fb
    x = b - fb * (b - a) / (fb - fa)
    lo, hi = a + 0.05 * (b - a), b - 0.05 * (b - a)
    if not math.isfinite(x) or not lo <= x <= hi:
        x = 0.5 * (a + b)
    return x


#: the range of the shape parameter c of :func:`shape_curve` searched by :func:`fit_shape`
SHAPE_RANGE = (1e-3, 1e3)


def shape_curve(x: np.ndarray | float, c: float) -> np.ndarray | float:
    """The model of the consolidated void ratio against the preparation friction.

    ``x = (mu - mu_min) / (mu_max - mu_min)`` and ``y = (e - e_min) / (e_max - e_min)``, both
    in [0, 1]: ``y = x (1 + c) / (x + c)`` (a hyperbola through (0, 0) and (1, 1), steep at
    small friction and flat at large, as e(mu) is; c > 0, smaller = more curved). Fitted to the
    density searches of the study's samples (300 to 4,000 disks) c lies in 0.15-0.30.
    """
    return x * (1.0 + c) / (x + c)


def shape_inverse(y: float, c: float) -> float:
    """The x of :func:`shape_curve` at ``y`` (0 <= y < 1 + c): ``x = y c / (1 + c - y)``."""
    return y * c / (1.0 + c - y)


def fit_shape(points: list[tuple[float, float]], prior: float) -> float:
    """The c of :func:`shape_curve` closest to ``points`` (x, y) in least squares (y residuals).

    No points: ``prior``. The minimum is found on a fixed logarithmic grid of
    :data:`SHAPE_RANGE` and refined by golden-section search around the best grid value (a
    deterministic result for the same points).
    """
    if not points:
        return float(prior)
    xs = np.array([p[0] for p in points], dtype=float)
    ys = np.array([p[1] for p in points], dtype=float)

    def cost(logc: float) -> float:
        return float(np.sum((ys - shape_curve(xs, math.exp(logc))) ** 2))

    lo, hi = math.log(SHAPE_RANGE[0]), math.log(SHAPE_RANGE[1])
    grid = np.linspace(lo, hi, 241)
    k = int(np.argmin([cost(g) for g in grid]))
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    g = 0.5 * (math.sqrt(5.0) - 1.0)
    for _ in range(60):
        c1, c2 = b - g * (b - a), a + g * (b - a)
        if cost(c1) <= cost(c2):
            b = c2
        else:
            a = c1
    return math.exp(0.5 * (a + b))


def _model_point(sr: SearchState, e_min: float, e_max: float, e_target: float,
                 prior: float) -> float:
    """The next search point s (package docstring, step 4): the inverse of the shape model
    fitted to the evaluations so far, kept 5 % of the bracket inside it (else Illinois)."""
    span = e_max - e_min
    pts = [(h["s"] ** 2, (h["void_ratio"] - e_min) / span) for h in sr.history
           if 0.0 < h["s"] < 1.0]
    c = fit_shape(pts, prior)
    y_target = (e_target - e_min) / span
    x = math.sqrt(max(shape_inverse(y_target, c), 0.0)) if y_target < 1.0 + c else math.inf
    a, b = sr.a, sr.b
    if not (math.isfinite(x) and a + 0.05 * (b - a) <= x <= b - 0.05 * (b - a)):
        return _next_point(sr)
    return x



def _search(cfg: RunConfig, stages: _Stages, e_min: float, e_max: float, e_target: float
            ) -> tuple[float, Simulation, list[dict[str, Any]], bool]:
    """Friction search (package docstring, step 4) between the limits ``e_min`` and
    ``e_max`` (-); returns (mu, sim, history, converged)."""
    s = cfg.sample
    journal = stages.journal
    mu_lo, mu_hi = s.emin_friction, s.emax_friction
    tol = s.e_tolerance

    def mu_of(x: float) -> float:
        return mu_lo + (mu_hi - mu_lo) * x * x

    saved = journal.data["search"]
    if saved is None:
        sr = SearchState.start(e_min, e_max, e_target, mu_lo, mu_hi, tol)
    else:
        sr = SearchState.from_dict(saved)
    while not sr.finished:
        i = sr.iteration
        if sr.end is not None:
            x = sr.end
        elif i >= s.max_search_iterations - 2:
            sr = replace(sr, finished=True)
            if journal.data["search"] is not None:  # saved with the next stage's progress
                journal.data["search"] = sr.to_dict()
            break
        elif s.search_shape is None:
            x = _next_point(sr)
        else:
            x = _model_point(sr, e_min, e_max, e_target, s.search_shape)
        mu = mu_of(x)
        stage = f"density search/{i}"
        sim, info = stages.compaction(stage, mu)
        info["friction"] = mu
        e = info["void_ratio"]
        f = e - e_target
        extra: dict[str, Any] = {}
        if sr.best_error is None or abs(f) < sr.best_error:
            extra["best"] = sim.get_state()
        sr = sr.evaluated(x, mu, e, f, tol)
        journal.finish(stage, info, search=sr.to_dict(), **extra)
    if journal.data["best"] is None:
        raise PreparationError(f"sample.max_search_iterations = {s.max_search_iterations}: "
                               "no friction was evaluated (need at least 3)")
    best = Simulation.from_state(journal.data["best"], threads=cfg.numerics.threads)
    return float(sr.best_friction), best, list(sr.history), bool(sr.converged)
