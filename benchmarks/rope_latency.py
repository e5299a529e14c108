"""Rope explorer latency: from a start/goal pair of data frames to the generated plan, and to its verdict.

    .venv/bin/python benchmarks/rope_latency.py                     # the shipped rope model, 12 random pairs
    .venv/bin/python benchmarks/rope_latency.py --pairs 30 --out benchmarks/results/rope_latency.json

What a goal click in the rope explorer runs, on the shared `RopeWorld` (explorer.rope_state), for pairs of the frames
the view shows (what a click can pick): "plan" is encode the two frames (looked up where their encodings are saved
beside the checkpoint, `explorer.rope_encodings`; `--no-saved-encodings` encodes every one), interpolate the codes
and decode by the model's noise (`RopeWorld.plan`: the tab draws the strip then); "judge" is the exact check of the plan's frames (`RopeWorld.judge`, shown when it finishes: the tracked check when
a step test is beside the checkpoint, as it is beside the shipped one). The exact
check's calibration runs once before the pairs and is not counted.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tyro

from cigan.errors import CiganError
from cigan.io import write_atomic
from explorer.registry import ASSETS
from explorer.rope_view import load_world


@dataclass
class Args:
    checkpoint: Path = ASSETS / "models" / "rope-cigan" / "checkpoint"
    pairs: int = 12
    """Random start/goal pairs of data frames."""
    seed: int = 0
    saved_encodings: bool = True
    """Use the encodings saved beside the checkpoint (`explorer.rope_encodings`); --no-saved-encodings: every
    frame is encoded at its click (the path of a checkpoint without the file)."""
    out: Path | None = None
    """Write the results as JSON here."""


def measure(args: Args) -> dict:
    """Load the model, calibrate the exact check, then time `args.pairs` plans and their checks."""
    t0 = time.perf_counter()
    world = load_world(args.checkpoint)
    load_s = time.perf_counter() - t0
    saved = len(world.own)
    if not args.saved_encodings:
        world.own.clear()
    if world.calibration is not None:
        world.calibration.result(1800)
    rng = np.random.default_rng(args.seed)
    plan_ms, judge_ms, feasible = [], [], []
    for _ in range(args.pairs):
        i, j = (int(k) for k in rng.choice(world.index, 2, replace=False))  # frames a click can pick
        t1 = time.perf_counter()
        plan = world.plan(i, j)
        t2 = time.perf_counter()
        world.judge(plan, timeout=600)
        feasible.append(plan.feasible)
        plan_ms.append(1000 * (t2 - t1))
        judge_ms.append(1000 * (time.perf_counter() - t2))
    world.close()
    p, q = np.array(plan_ms), np.array(judge_ms)
    result = {"checkpoint": str(args.checkpoint), "pairs": args.pairs, "load_s": load_s,
              "saved_encodings": saved if args.saved_encodings else 0, "shown_frames": len(world.index),
              "plan_ms_median": float(np.median(p)), "plan_ms_p95": float(np.percentile(p, 95)),
              "judge_ms_median": float(np.median(q)), "judge_ms_p95": float(np.percentile(q, 95)),
              "check": "none" if world.calibration is None else "chamfer" if world.step_test is None else "tracked",
              "feasible": sum(f is True for f in feasible),
              "load_average_1min": os.getloadavg()[0], "cpus": os.cpu_count()}
    return result


def main(args: Args) -> None:
    result = measure(args)
    print(f"rope: plan median {result['plan_ms_median']:.0f} ms, p95 "
          f"{result['plan_ms_p95']:.0f} ms; exact check ({result['check']}) median {result['judge_ms_median']:.0f} "
          f"ms, p95 {result['judge_ms_p95']:.0f} ms over {args.pairs} pairs, {result['feasible']} feasible (loaded "
          f"in {result['load_s']:.1f} s; "
          f"{result['saved_encodings']} of the {result['shown_frames']} shown frames' encodings saved)")
    if args.out is not None:
        write_atomic(args.out, (json.dumps(result, indent=1) + "\n").encode())


if __name__ == "__main__":
    try:
        main(tyro.cli(Args))
    except CiganError as e:
        sys.exit(f"error: {e}")
