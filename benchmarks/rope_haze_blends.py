"""Can the haze floor make a blend of two ropes one rope? The 57 test tasks' crossfade frames through the gate.

    python benchmarks/rope_haze_blends.py --data DATA --calibration CAL --floors 0 0.3 0.5

`cigan.rope.model.clear_haze` turns pixels dimmer than a floor into background in a model's decoded frames. A
blend's weaker rope is cleared when it is dimmer than the floor, and then the frame IS one rope (its stronger
one); when it is brighter, the blend stays a blend. This measures both on the benchmark's own crossfade control:
each inner frame of each task's crossfade (start→goal blend weights 1/9 … 8/9, as `cigan.rope.check.crossfade`)
and each inner frame of the real path (which a floor must not break), through the exact check's gate
(`rope_samples.gate`: fitted from the nearest training frames), once per floor. Writes `--out` (JSON) and prints a
table: the share of frames one rope per blend weight and floor, and the share of crossfade plans whose every inner
frame is one rope (a plan that passes the gate must also pass the step test: a crossfade whose ghosts are cleared
jumps from the start rope to the goal rope).
"""

from __future__ import annotations

import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import tyro

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling benchmarks' tasks, calibration and gate
from rope_plans import rope_area  # noqa: E402
from rope_samples import calibration, gate  # noqa: E402

from cigan.errors import CiganError  # noqa: E402
from cigan.io import jsonable, write_json  # noqa: E402
from cigan.rope import check, dataset  # noqa: E402
from cigan.rope.model import clear_haze  # noqa: E402


@dataclass
class Args:
    data: Path = Path("runs/rope-data")
    """The rope data (`cigan data rope --runs 300 --seed 0`: the shipped model's)."""
    calibration: Path = Path("runs/rope-calibration.json")
    """rope_samples.py's calibration cache (made here when missing)."""
    floors: tuple[float, ...] = (0.0, 0.3, 0.5)
    n_tasks: int = 57
    n_frames: int = 10
    min_distance: float = 0.25
    """Tasks: least rope-shape distance between start and goal (`cigan.rope.check.tasks`, rope_plans.py's default)."""
    hold_out: float = 0.2
    """Share of the runs held out (the last ones, as rope_train.py): the tasks' runs."""
    calib_pairs: int = 200
    calib_share: float = 0.2
    seed: int = 0
    threads: int = 1
    out: Path = Path("benchmarks/results/rope_haze_floor/blends.json")


def main(args: Args) -> dict:
    torch.set_num_threads(args.threads)
    data = dataset.load(args.data)
    held = check.held_out_runs(data, args.hold_out)
    train_runs = np.setdiff1d(data.runs(), held)
    reference = data.subset(train_runs)
    cal = calibration(args, data, train_runs)
    area = rope_area(reference)
    tk = check.tasks(data, n=args.n_tasks, min_pokes=5, max_pokes=9, runs=held, seed=args.seed,
                     min_distance=args.min_distance)
    T = args.n_frames
    fade = np.stack([check.crossfade(data.frames[a], data.frames[b], T)[1:-1] for a, b in tk])  # (n, T-2, 64, 64)
    real = np.stack([check.real_path(data, a, b, T)[0][1:-1] for a, b in tk])
    out = {"command": " ".join(sys.argv), "args": {k: str(v) if isinstance(v, Path) else v for k, v in asdict(args).items()},
           "calibration": cal.to_dict(), "weights": (np.arange(1, T - 1) / (T - 1)).tolist(), "floors": {}}
    print(f"{len(tk)} tasks, {T - 2} inner frames each; gate {cal.gate:.3f} RMS, {cal.unexplained:.1f} px")
    print("| floor | crossfade frames one rope, by the goal's weight " + " ".join(
        f"{w:.2f}" for w in out["weights"]) + " | crossfade plans, every inner frame one rope | real inner frames one rope |")
    for floor in args.floors:
        t0 = time.perf_counter()
        f = clear_haze(torch.as_tensor(fade.reshape(-1, 64, 64)), floor).numpy()
        r = clear_haze(torch.as_tensor(real.reshape(-1, 64, 64)), floor).numpy()
        p_f = gate(f, reference, cal, area)[0].reshape(len(tk), T - 2)
        p_r = gate(r, reference, cal, area)[0]
        row = {"crossfade_by_weight": p_f.mean(0).tolist(), "crossfade_plans_all_one_rope": float(p_f.all(1).mean()),
               "real_frames": float(p_r.mean()), "s": time.perf_counter() - t0}
        out["floors"][f"{floor:g}"] = row
        print(f"| {floor:g} | " + " ".join(f"{100 * v:.0f}%" for v in row["crossfade_by_weight"]) +
              f" | {100 * row['crossfade_plans_all_one_rope']:.0f}% | {100 * row['real_frames']:.0f}% |", flush=True)
    write_json(args.out, jsonable(out))
    return out


if __name__ == "__main__":
    try:
        main(tyro.cli(Args))
    except CiganError as e:
        raise SystemExit(f"error: {e}") from None
