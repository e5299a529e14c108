"""Are a plan's steps single pokes, whether or not its frames are one rope? The tracked check's step test alone.

    python benchmarks/rope_steps.py --states \
        "Causal InfoGAN, seed 1=benchmarks/results/rope_plans_tracked/seed1_encoded/states.npz:Causal InfoGAN" \
        "real path=benchmarks/results/rope_subpixel_gate/test/states.npz:real path/tracked" \
        --out benchmarks/results/rope_steps

The tracked check (`cigan.rope.tracked_check`) fails most generated plans on their first frame that is not one
rope, so its verdicts say little about the steps of the plans it rejects. This reads the states it recovered
(`benchmarks/rope_plans.py` saves them as states.npz; `benchmarks/rope_subpixel.py` for the controls) and applies
only the step test at the step-test file's thresholds to every plan: each moving step (≥ the stay threshold) must
be ≤ one poke and replay (`cigan.rope.poke_replay.poke_residual`) to ≤ the residual. Per set of plans: the share
of moving steps within one poke, the share of those that replay as one poke, and the plans whose every step passes
— what the check would pass if every frame were one rope and both ends matched. A state fitted to a frame that is
not one rope is whatever rope explains it best, so the generated plans' numbers read "the steps of the ropes that
best explain G's frames". Writes results.json and table.md.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tyro

from cigan.errors import CiganError
from cigan.io import jsonable, write_atomic, write_json
from cigan.rope.poke_replay import poke_residual
from cigan.rope.simulator import curve_distance
from cigan.rope.tracked_check import StepTest

RESULTS = Path(__file__).parent / "results"


@dataclass
class Args:
    states: tuple[str, ...]
    """Sets of plans, each "LABEL=PATH:KEY": the array KEY (n, T, L, 2) of the states.npz at PATH."""
    step_test: Path = RESULTS / "rope_subpixel_gate/dev/step_test.json"
    """The tracked check's thresholds (one poke, replay residual)."""
    calibration: Path = RESULTS / "rope_subpixel_gate/test/results.json"
    """A results.json whose `calibration.stay` is the check's stay threshold (steps below it are stays, not
    replayed); the default is the test run that calibrated the controls' check."""
    seed: int = 0
    out: Path = RESULTS / "rope_steps"


def parse(item: str) -> tuple[str, Path, str]:
    label, sep, rest = item.partition("=")
    path, sep2, key = rest.rpartition(":")
    if not sep or not sep2 or not label or not key:
        raise CiganError(f"--states {item!r}: expected LABEL=PATH:KEY")
    return label, Path(path), key


def load_states(path: Path, key: str) -> np.ndarray:
    if not path.is_file():
        raise CiganError(f"{path}: not found (benchmarks/rope_plans.py with --step-test writes states.npz)")
    with np.load(path) as z:
        if key not in z:
            raise CiganError(f"{path}: no array {key!r} (it has {', '.join(sorted(z))})")
        s = z[key].astype(np.float64)
    if s.ndim != 4 or s.shape[-1] != 2:
        raise CiganError(f"{path}:{key}: expected states (n, T, L, 2), got shape {s.shape}")
    return s


def step_test(states: np.ndarray, one_poke: float, residual: float, stay: float, seed: int = 0) -> dict:
    """The step test alone on plans (n, T, L, 2) (plans with an unfitted frame, NaN, are left out): per moving step
    its size and replay residual (NaN above one poke: not replayed), and which plans pass."""
    fitted = np.isfinite(states).all((1, 2, 3))
    s = states[fitted]
    steps = curve_distance(s[:, 1:], s[:, :-1])  # (n, T-1)
    moving = steps >= stay
    within = moving & (steps <= one_poke)
    res = np.full(steps.shape, np.nan)
    if within.any():
        res[within] = poke_residual(s[:, :-1][within], s[:, 1:][within], seed=seed)[0]
    step_ok = ~moving | (within & (np.nan_to_num(res, nan=np.inf) <= residual))
    # How evenly a plan spreads its change: its largest step over its median step (1: even; a plan that stands
    # still and then jumps: large). Plans that do not move at all are left out.
    med = np.median(steps, axis=1)
    evenness = steps.max(1)[med > 0] / med[med > 0]
    return {"n_plans": int(len(states)), "n_fitted": int(fitted.sum()), "moving_steps": int(moving.sum()),
            "within_one_poke": float(within.sum() / max(moving.sum(), 1)),
            "replayed_as_one_poke": float((within & (res <= residual)).sum() / max(within.sum(), 1)),
            "moving_steps_passing": float((moving & step_ok).sum() / max(moving.sum(), 1)),
            "residual_median": float(np.nanmedian(res)) if within.any() else float("nan"),
            "plans_passing": float(step_ok.all(1).mean()) if len(s) else float("nan"),
            "plans_passing_n": int(step_ok.all(1).sum()),
            "largest_over_median_step": float(np.median(evenness)) if len(evenness) else float("nan"),
            "residuals": res[within].tolist()}


def table(rows: dict, st: dict, command: str) -> str:
    pc = lambda x: f"{100 * x:.1f}%"
    lines = ["# The tracked check's step test alone", "", f"`{command}` — one poke {st['one_poke']:g}, replay residual "
             f"{st['replay_residual']:g}; every fitted plan, whether or not its frames pass the gate or its ends match.",
             "", "| plans | fitted / all | moving steps | within one poke | of those, replayed as one poke | "
             "residual (median) | moving steps passing | plans whose every step passes | largest / median step (median "
             "plan) |", "|---|---|---|---|---|---|---|---|---|"]
    for label, r in rows.items():
        lines.append(f"| {label} | {r['n_fitted']} / {r['n_plans']} | {r['moving_steps']} | {pc(r['within_one_poke'])} | "
                     f"{pc(r['replayed_as_one_poke'])} | {r['residual_median']:.3f} | {pc(r['moving_steps_passing'])} | "
                     f"{pc(r['plans_passing'])} ({r['plans_passing_n']}) | {r['largest_over_median_step']:.2f} |")
    return "\n".join(lines) + "\n"


def main(args: Args) -> dict:
    st = StepTest.load(args.step_test).to_dict()
    try:
        stay = float(json.loads(args.calibration.read_text())["calibration"]["stay"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise CiganError(f"{args.calibration}: no calibration.stay ({type(e).__name__}: {e})") from None
    sets = [parse(x) for x in args.states]
    loaded = {label: load_states(path, key) for label, path, key in sets}  # every input checked before the replays
    rows = {}
    for label, s in loaded.items():
        t0 = time.perf_counter()
        rows[label] = step_test(s, st["one_poke"], st["replay_residual"], stay, args.seed)
        rows[label]["replay_s"] = time.perf_counter() - t0
        print(f"{label}: {rows[label]['plans_passing_n']} of {rows[label]['n_fitted']} plans pass the step test "
              f"({rows[label]['replay_s']:.0f} s)", flush=True)
    command = "python benchmarks/rope_steps.py" + "".join(f' "{a}"' if " " in a else f" {a}" for a in sys.argv[1:])
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "results.json", jsonable({"command": command, "step_test": {k: v for k, v in st.items()
                                                                                       if k != "profile"},
                                                    "stay": stay, "sets": {l: str(p) + ":" + k for l, p, k in sets},
                                                    "rows": rows}))
    text = table(rows, st, command)
    write_atomic(args.out / "table.md", text.encode())
    print(text)
    return rows


if __name__ == "__main__":
    try:
        main(tyro.cli(Args))
    except CiganError as e:
        raise SystemExit(f"error: {e}")
