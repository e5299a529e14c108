"""Put a trained rope run in place as the shipped rope model (assets/models/rope-cigan), with the settings its plans
were measured with.

    python benchmarks/ship_rope.py --run RUNS/causal_w32_s2 --hybrid-restarts 2 --hybrid-steps 400 --haze-floor 0.3
    python -m explorer.rope_encodings            # then the shown frames' encodings, saved beside the checkpoint

The run's checkpoint is loaded (`RopeAbstraction.load`), given the planning settings (saved in its config's meta,
so the explorer and `rope_plans.py --runs assets/models --models rope-cigan` plan as the benchmark did) and saved at
`--storage` (float16 halves the file; `cigan.model.checkpoint`); its summary.json is copied with `args.data` set to
null, so that readers regenerate the data from its recorded seed instead of reading a path of this machine. The
classifier folder is kept. The new checkpoint is written beside the old one and swapped in only when complete, so
a failure leaves the shipped model as it was; the old encodings.npz goes with the old checkpoint (its digest names
the old weights). The tracked check's thresholds (`--step-test`, the benchmark's dev choice) go beside it as
step_test.json, so that the explorer's verdict is the benchmark's judge.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import tyro

from cigan.errors import CiganError
from cigan.io import write_json
from cigan.model.checkpoint import STORAGES
from cigan.rope.model import RopeAbstraction
from cigan.rope.tracked_check import StepTest
from explorer.registry import ASSETS


STEP_TEST = ASSETS.parent / "benchmarks" / "results" / "rope_subpixel_gate" / "dev" / "step_test.json"
"""The thresholds the benchmark's tracked check uses, chosen on dev tasks (`benchmarks/rope_subpixel.py`)."""


@dataclass
class Args:
    run: Path
    """A `benchmarks/rope_train.py` run folder (checkpoint/ and summary.json)."""
    out: Path = ASSETS / "models" / "rope-cigan"
    checkpoint: str = "checkpoint"
    """The checkpoint folder inside --run."""
    hybrid_restarts: int | None = None
    """The hybrid encoder's restarts (None: the run's own)."""
    hybrid_steps: int | None = None
    """The hybrid encoder's Adam steps (None: the run's own)."""
    haze_floor: float | None = None
    """Decoded pixels dimmer than this share of full rope brightness become background (None: the run's own)."""
    storage: Literal["float32", "float16"] = "float16"
    """How the weight matrices are stored (`cigan.model.checkpoint.STORAGES`)."""
    step_test: Path | None = STEP_TEST
    """The tracked check's thresholds (`cigan.rope.tracked_check.StepTest`), saved beside the checkpoint so that
    the explorer judges plans as the benchmark does (None: the explorer falls back to the chamfer check)."""


def main(args: Args) -> Path:
    src = args.run / args.checkpoint
    if not (src / "config.json").is_file():
        raise CiganError(f"--run {str(args.run)!r} has no {args.checkpoint}/config.json")
    if not (args.run / "summary.json").is_file():
        raise CiganError(f"--run {str(args.run)!r} has no summary.json (the training run's record)")
    if args.storage not in STORAGES:
        raise CiganError(f"--storage must be one of {', '.join(STORAGES)}, got {args.storage!r}")
    options = {k: v for k, v in (("hybrid_restarts", args.hybrid_restarts), ("hybrid_steps", args.hybrid_steps),
                                 ("haze_floor", args.haze_floor)) if v is not None}
    model = RopeAbstraction.load(src, **options)
    step_test = None if args.step_test is None else StepTest.load(args.step_test)  # refused by name if unreadable
    summary = json.loads((args.run / "summary.json").read_text())
    summary.setdefault("args", {})["data"] = None
    summary["shipped_from"] = {"run": args.run.name, "checkpoint": args.checkpoint, "options": options,
                               "storage": args.storage}

    args.out.mkdir(parents=True, exist_ok=True)
    new, old, dst = args.out / ".checkpoint.new", args.out / ".checkpoint.old", args.out / "checkpoint"
    new_summary, new_step = args.out / ".summary.json.new", args.out / ".step_test.json.new"
    for p in (new, old):
        shutil.rmtree(p, ignore_errors=True)
    try:
        model.save(new, storage=args.storage)
        RopeAbstraction.load(new)  # what was written reads back before it replaces anything
        write_json(new_summary, summary)
        if step_test is not None:
            step_test.save(new_step)
    except BaseException:
        shutil.rmtree(new, ignore_errors=True)
        new_summary.unlink(missing_ok=True)
        new_step.unlink(missing_ok=True)
        raise
    # every file is complete: swap them in (renames; the old checkpoint is kept until they are done)
    if dst.exists():
        os.replace(dst, old)
    os.replace(new, dst)
    os.replace(new_summary, args.out / "summary.json")
    if step_test is not None:
        os.replace(new_step, args.out / "step_test.json")
    else:  # a step test left from the model before would judge this one by thresholds it was not shipped with
        (args.out / "step_test.json").unlink(missing_ok=True)
    shutil.rmtree(old, ignore_errors=True)
    size = sum(p.stat().st_size for p in dst.iterdir())
    print(f"shipped {src} as {dst} ({size / 1e6:.1f} MB, {args.storage}; {options or 'its own settings'}); "
          "now run `python -m explorer.rope_encodings` for the shown frames' encodings")
    return dst


if __name__ == "__main__":
    try:
        main(tyro.cli(Args))
    except CiganError as e:
        sys.exit(f"error: {e}")
