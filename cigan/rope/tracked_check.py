"""The exact check with a sub-pixel tracked fit and a simulator replay of every step (`check_plans_tracked`).

`cigan.rope.check.check_plans` recovers each frame's rope by a chamfer fit, about a pixel off (0.02 Hausdorff
median), and calls a step feasible when consecutive recovered ropes are within one poke. On those fits no one-poke
threshold passes ≥ 90% of real paths while passing ≤ 2% of the same frames in shuffled order
(`benchmarks/rope_check_dev.py`). Here, on top of the chamfer check:

1. every frame's state is **tracked** (`cigan.rope.subpixel.track`, from the task's true start): the best by the
   frame's brightness among the refined chamfer fit and refined one-poke moves of the previous frame's state
   (0.008 median Hausdorff on real frames);
2. the **gate** takes a frame as one rope when its chamfer fit *or* its tracked state explains it (a frame is one
   rope if some one rope renders it; the thresholds are the chamfer calibration's, `Calibration`);
3. the **steps and ends** are measured on the tracked states against `StepTest.one_poke`;
4. every moving step (≥ the stay threshold) of a plan that passed 1-3 is **replayed** through the simulator
   (`cigan.rope.poke_replay.poke_residual`): some one poke of the earlier state must land within
   `StepTest.replay_residual` of the later one, so two small pokes in one step (a shuffled real path) fail.

The two thresholds of `StepTest` are chosen on dev tasks by `benchmarks/rope_subpixel.py` (most real paths passed
with ≤ 2% of the shuffled ones) and saved with the brightness profile as one JSON (`StepTest.save`). The replay is a
random local search whose draws depend on which steps are replayed together, so a plan's residuals here can differ
in the last digits from that benchmark's (which replays more plans at once); it is an upper bound either way.
Cost on one thread: about 1 s a frame for the tracking and 1 s a moving step for the replay.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from cigan.errors import CiganError
from cigan.io import write_json
from cigan.rope import check, subpixel
from cigan.rope.simulator import RopeParams
from cigan.rope.subpixel import RopeProfile

__all__ = ["StepTest", "check_plans_tracked", "data_params", "frame_numbers"]


@dataclass(frozen=True)
class StepTest:
    """The tracked check's own thresholds and the brightness profile its fit uses (`cigan.rope.subpixel`)."""

    profile: RopeProfile
    one_poke: float
    """Largest step and end error (Hausdorff, table units) between tracked states."""
    replay_residual: float
    """Largest distance from a moving step's later state to the best one-poke replay of its earlier state."""
    gate: str = "either"
    """"either": a frame is one rope when its chamfer fit or its tracked state passes the gate; "chamfer": only
    the chamfer fit counts (the gate of `check.check_plans`)."""
    source: str = ""
    """Where the thresholds were chosen (the dev run's results file)."""

    def __post_init__(self):
        if self.gate not in ("either", "chamfer"):
            raise CiganError(f"step test: gate is 'either' or 'chamfer', got {self.gate!r}")

    def to_dict(self) -> dict:
        return {"profile": self.profile.to_dict(), "one_poke": self.one_poke,
                "replay_residual": self.replay_residual, "gate": self.gate, "source": self.source}

    @classmethod
    def from_dict(cls, d: dict, where: str = "step test") -> "StepTest":
        missing = [k for k in ("profile", "one_poke", "replay_residual") if k not in d]
        if missing:
            raise CiganError(f"{where}: missing field(s) {', '.join(missing)}")
        return cls(RopeProfile.from_dict(d["profile"]), float(d["one_poke"]), float(d["replay_residual"]),
                   str(d.get("gate", "either")), str(d.get("source", "")))

    def save(self, path: str | Path) -> None:
        write_json(Path(path), self.to_dict())

    @classmethod
    def load(cls, path: str | Path) -> "StepTest":
        path = Path(path)
        try:
            d = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise CiganError(f"{path}: cannot read the step test ({e})") from None
        return cls.from_dict(d, str(path))


def data_params(data) -> RopeParams:
    """The rope parameters the data was simulated with (its meta's "params"), else the defaults: the replay and
    the tracking must move the rope as the data's simulator did."""
    meta = getattr(data, "meta", None)
    return RopeParams(**meta["params"]) if meta and "params" in meta else RopeParams()


def frame_numbers(frames: np.ndarray, states: np.ndarray, cal: check.Calibration):
    """Per frame (n, T): the gate's three numbers of `states` (n, T, L, 2) against `frames` and whether it passes."""
    f, x = frames.reshape(-1, *frames.shape[2:]), states.reshape(-1, *states.shape[2:])
    extra, missing = check.unexplained(f, x)
    res, unexp, area = check.residual(f, x), extra + missing, check.rope_area(x)
    shape = frames.shape[:2]
    return (res.reshape(shape), unexp.reshape(shape), area.reshape(shape),
            check.gate_passes(res, unexp, area, cal).reshape(shape))


def check_plans_tracked(plans, starts: np.ndarray, goals: np.ndarray, reference, calibration: check.Calibration,
                        step_test: StepTest, params: RopeParams = RopeParams(), *, seed: int = 0, **fit
                        ) -> list[check.PlanVerdict]:
    """The tracked check (module doc) of plans (n, T, 64, 64) from true start states to true goal states (n, L, 2);
    `reference` seeds the chamfer fits as in `check.check_plans`. The verdicts' states are the tracked ones; a frame's
    residual and unexplained brightness are those of the fit the gate took (the tracked one when both pass, the
    one with less unexplained brightness when neither does). `fit`: options of the chamfer fits
    (`check.fit_states`), as in `check.check_plans`."""
    from cigan.rope.poke_replay import poke_residual

    try:
        plans = np.asarray(plans, np.float32)
    except ValueError:  # plans of different lengths
        plans = np.empty(0)
    if plans.ndim != 4:
        raise CiganError("check_plans_tracked needs plans of one length as one array (n, T, 64, 64)"
                        + (f", got shape {plans.shape}" if plans.size else ", got plans of different lengths"))
    base = check.check_plans(plans, starts, goals, reference, calibration, **fit)  # validates the rest
    chamfer = np.stack([v.states for v in base])
    tracked = subpixel.track(plans, chamfer, starts, calibration.link, step_test.profile, params)[0]
    c_res, c_unexp = np.stack([v.residual for v in base]), np.stack([v.unexplained for v in base])
    c_area = check.rope_area(chamfer.reshape(-1, *chamfer.shape[2:])).reshape(c_res.shape)
    c_ok = check.gate_passes(c_res, c_unexp, c_area, calibration)
    t_res, t_unexp, t_area, t_ok = frame_numbers(plans, tracked, calibration)
    use_t = (t_ok | (~c_ok & (t_unexp <= c_unexp))) if step_test.gate == "either" else np.zeros_like(c_ok)
    res, unexp, area = (np.where(use_t, a, b) for a, b in ((t_res, c_res), (t_unexp, c_unexp), (t_area, c_area)))
    cal = replace(calibration, one_poke=step_test.one_poke)
    starts, goals = np.asarray(starts, np.float64), np.asarray(goals, np.float64)
    verdicts = [check._verdict(tracked[k], res[k], unexp[k], area[k], starts[k], goals[k], cal, None)
                for k in range(len(plans))]
    # the replay, on the moving steps of the plans that passed everything else (one batch: the costly part)
    live = [k for k, v in enumerate(verdicts) if v.feasible]
    steps = [(k, t) for k in live for t in np.flatnonzero(verdicts[k].steps >= cal.stay)]
    if steps:
        k, t = np.asarray(steps).T
        r = poke_residual(tracked[k, t], tracked[k, t + 1], params, seed=seed)[0]
        for kk in np.unique(k):
            mine = k == kk
            worst = int(np.argmax(r[mine]))
            if r[mine][worst] > step_test.replay_residual:
                tt = int(t[mine][worst])
                n_bad = int((r[mine] > step_test.replay_residual).sum())
                verdicts[kk] = replace(verdicts[kk], feasible=False, reason=(
                    f"step {tt}→{tt + 1} is not one poke: its best one-poke replay lands {r[mine][worst]:.3f} from "
                    f"the next state > {step_test.replay_residual:.3f} ({n_bad} such steps)"))
    return verdicts
