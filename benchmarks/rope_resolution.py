"""Can a rope model draw at 32×32? Real frames pooled to 32 px and brought back to 64 px, through the rope check's gate.

    python benchmarks/rope_resolution.py --data DATA          # DATA: the 57-task benchmark's data (rope_plans.py)

`TrainConfig.net_resolution = 32` has G draw 32×32 frames that a fixed bicubic upsampling (`Upsample64`) brings to
64×64, and D and Q average-pool their inputs to 32×32. That is only worth training if a 32-px rope, so upsampled,
still passes the exact check's gate (`cigan.rope.check`): this takes `--n` held-out real frames (hits), pools them
2×2 (what D sees of a real frame), upsamples them back by bicubic (`Upsample64`, what G's 64-px frame is made by)
and by bilinear interpolation for comparison, and fits and gates every version as rope_samples.py does (from the
true state and the nearest training frames, the check's calibration of rope_plans.py). Prints a table and writes
`--out`/resolution.json.
"""

from __future__ import annotations

import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
import tyro

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rope_plans import load_data, rope_area  # noqa: E402
from rope_samples import calibration, gate, q  # noqa: E402

from cigan.io import jsonable, write_json
from cigan.model.dcgan import Upsample64
from cigan.rope.simulator import curve_distance


@dataclass
class Args:
    data: Path | None = None
    """The saved RopeData folder of the benchmark; None: regenerate it (generate(300, pokes_per_run=30, seed=0))."""
    n: int = 60
    """Held-out real frames (hits)."""
    calibration: Path = Path("runs/rope-calibration.json")
    """rope_samples.py's cache of the check's calibration."""
    calib_pairs: int = 200
    calib_share: float = 0.2
    seed: int = 0
    threads: int = 1
    out: Path = Path("runs/rope-resolution")


def main(args: Args) -> dict:
    torch.set_num_threads(args.threads)
    summary = {"args": {"n_runs": 300, "pokes_per_run": 30, "data_seed": 0, "hold_out": 0.2}}
    data, held, _ = load_data(args, summary)
    train_runs = np.setdiff1d(data.runs(), held)
    reference = data.subset(train_runs)
    cal = calibration(args, data, train_runs)
    area = rope_area(reference)
    pool = data.subset(held)
    hits = np.flatnonzero(np.nan_to_num(pool.actions[:, 3]) == 1)
    idx = np.random.default_rng(args.seed).choice(hits, min(args.n, len(hits)), replace=False)
    x, x_true = pool.frames[idx], pool.nodes[idx].astype(np.float64)
    small = F.avg_pool2d(torch.as_tensor(x)[:, None], 2)
    versions = {"64 px (the frames)": x,
                "32 px, bicubic (Upsample64)": Upsample64()(small)[:, 0].numpy(),
                "32 px, bilinear": F.interpolate(small, scale_factor=2, mode="bilinear",
                                                 align_corners=False)[:, 0].numpy()}
    out = {"command": " ".join(sys.argv), "args": {k: str(v) if isinstance(v, Path) else v for k, v in asdict(args).items()},
           "calibration": cal.to_dict(), "versions": {}}
    print("| frames | pass the gate | residual (median) | unexplained px (median) | fitted rope's error (median) |")
    print("|---|---|---|---|---|")
    for name, frames in versions.items():
        p, r, u, st = gate(frames.astype(np.float32), reference, cal, area, init=x_true)
        err = np.where(np.isfinite(st[:, 0, 0]), curve_distance(np.nan_to_num(st), x_true), np.inf)
        row = {"pass_gate": float(p.mean()), "residual": q(r), "unexplained": q(u), "fit_error": q(err), "n": len(x)}
        out["versions"][name] = row
        print(f"| {name} | {100 * row['pass_gate']:.0f}% | {row['residual']['p50']:.3f} | "
              f"{row['unexplained']['p50']:.1f} | {row['fit_error']['p50']:.3f} |", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "resolution.json", jsonable(out))
    return out


if __name__ == "__main__":
    main(tyro.cli(Args))
