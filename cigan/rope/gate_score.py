"""The exact check's gate as a score of single frames, for choosing among generated candidates.

Issue 14's lead "best-of-K by the exact gate's score rather than the classifier": a generator that draws one rope
on a fair share of its samples near a plan's line (README, "Choosing frames by the gate") can have its plan's frames
picked among K candidates by whether the check's gate takes them as one rope. This is not the pure imagined
protocol: the gate's fit seeds from the check's reference frames (the training runs' frames and their states), so a
planner using this score reads the judge's data at plan time — no reference frame enters a plan, but the judge
chooses among G's frames. Results made with it say so.

Each frame is fitted alone (`check.fit_frames`: from its nearest reference frame's state, polished as the check
does), not tracked through a plan as the check does, so the score approximates the check's gate rather than being
it. Frames whose residual cannot be under the gate for any rope (`lower_bound`) are scored without a fit; the rest
are fitted in chunks of similar bright-pixel counts, because `check.fit_states` pads a batch to its brightest
frame's pixel count (one hazy frame slows a whole batch many times over).
"""

from __future__ import annotations

import numpy as np

from cigan.errors import CiganError
from cigan.rope import check
from cigan.rope.render import render_clean


def rope_area_bound(reference, n: int = 2000, margin: float = 1.5, seed: int = 0) -> int:
    """An upper bound on the pixels that one rope's render can cover: the largest count over `n` reference states ×
    `margin` (a fit may stretch links a little)."""
    idx = np.random.default_rng(seed).choice(len(reference), min(n, len(reference)), replace=False)
    return int(np.ceil(margin * (render_clean(reference.nodes[idx]) > -1).sum((1, 2)).max()))


def lower_bound(frames: np.ndarray, area: int) -> np.ndarray:
    """(B,) a lower bound of the gate's residual for ANY rope state: a render is exactly -1 outside at most `area`
    pixels, so the error is at least that of the frame's 4096 - area smallest (f + 1)² against -1."""
    e = np.sort(((np.asarray(frames, np.float32).reshape(len(frames), -1) + 1) ** 2), axis=1)
    return np.sqrt(e[:, :e.shape[1] - area].sum(1) / e.shape[1])


UNFITTED = 100.0
"""The excess of a frame no rope can explain (its residual's lower bound is over the gate), besides that bound."""


class GateScore:
    """`score(frames)` → (B,) excess over the gate (0: the frame passes; else ≥ 1, see `excess`), from single-frame
    fits against `reference` at `calibration`'s gate."""

    def __init__(self, reference, calibration: check.Calibration, *, chunk: int = 64, area: int | None = None):
        if reference.nodes is None:
            raise CiganError("GateScore: the reference data needs ground-truth nodes (generated data)")
        self.reference, self.cal, self.chunk = reference, calibration, chunk
        self.area = rope_area_bound(reference) if area is None else int(area)

    def numbers(self, frames: np.ndarray) -> dict[str, np.ndarray]:
        """Per frame: residual, unexplained, area (NaN where not fitted), lower bound, fitted (bool), passes."""
        frames = np.asarray(frames, np.float32)
        B = len(frames)
        lb = lower_bound(frames, self.area)
        res, unexp, area = (np.full(B, np.nan) for _ in range(3))
        todo = np.flatnonzero(lb <= self.cal.gate)
        bright = ((frames.reshape(B, -1) + 1.0) / 2.0 > 0.15).sum(1)
        todo = todo[np.argsort(bright[todo], kind="stable")]  # similar pixel counts share a chunk
        for c in range(0, len(todo), self.chunk):
            idx = todo[c:c + self.chunk]
            s, r, u = check.fit_frames(frames[idx], self.reference, self.cal.link)
            res[idx], unexp[idx], area[idx] = r, u, check.rope_area(s)
        fitted = ~np.isnan(res)
        passes = np.zeros(B, bool)
        passes[fitted] = check.gate_passes(res[fitted], unexp[fitted], area[fitted], self.cal)
        return {"residual": res, "unexplained": unexp, "area": area, "lower_bound": lb, "fitted": fitted,
                "passes": passes}

    def excess(self, numbers: dict[str, np.ndarray]) -> np.ndarray:
        """(B,) 0 where a frame passes; else 1 plus its relative excesses over the gate's thresholds, summed — so a
        chain weighing this by more than its judge's range first has the fewest frames off the gate (a frame not
        fitted counts 100 plus its lower bound over the gate, ranking below any fitted frame short of a blank one)."""
        cal = self.cal
        fitted = numbers["fitted"]
        out = np.zeros(len(fitted))
        r, u, a = (numbers[k][fitted] for k in ("residual", "unexplained", "area"))
        out[fitted] = 1.0 + (np.clip(r / cal.gate - 1.0, 0, None) + np.clip(u / cal.unexplained - 1.0, 0, None)
                         + np.clip(1.0 - a / cal.min_area, 0, None))
        out[~fitted] = UNFITTED + numbers["lower_bound"][~fitted] / cal.gate
        out[numbers["passes"]] = 0.0
        return out

    def __call__(self, frames: np.ndarray) -> np.ndarray:
        return self.excess(self.numbers(frames))
