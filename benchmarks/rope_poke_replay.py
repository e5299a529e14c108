"""How closely one simulated poke replays real steps of 1, 2 and 3 hits, on ground-truth rope states.

    python benchmarks/rope_poke_replay.py --data runs/rope-data --out benchmarks/results/rope_poke_replay.json

The resolution `cigan.rope.poke_replay` has before any fit error: steps (frame i → frame j of one run) whose frames
are exactly `hits` hits apart, from the dev runs of `benchmarks/rope_check_dev.py` (training runs outside the
check's calibration runs), replayed from the true state of frame i; quantiles of the residual (curve distance of
the best poke's result to frame j's true state) and of the step's own size. Prints a table and writes JSON.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tyro

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rope_plans import dev_runs  # noqa: E402

from cigan.io import jsonable, write_json  # noqa: E402
from cigan.rope import check, dataset  # noqa: E402
from cigan.rope.poke_replay import poke_residual  # noqa: E402
from cigan.rope.simulator import curve_distance  # noqa: E402


@dataclass
class Args:
    data: Path = Path("runs/rope-data")
    """The saved RopeData folder (the one rope_check_dev.py reads)."""
    n: int = 100
    """Steps per number of hits."""
    hits: tuple[int, ...] = (1, 2, 3)
    calib_share: float = 0.2
    seed: int = 0
    out: Path = Path("benchmarks/results/rope_poke_replay.json")


def steps_with_hits(data, runs: np.ndarray, k: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """(≤ n, 2) frame pairs (i, j) of one run of `runs`, j after i, with exactly k hits from i to j (frame j itself
    a hit, so the last action moved the rope)."""
    hit = np.nan_to_num(data.actions[:, 3]) == 1
    cum = np.cumsum(hit)
    out = []
    for r in runs:
        m = np.flatnonzero(data.run == r)
        i, j = np.triu_indices(len(m), 1)
        ok = (cum[m[j]] - cum[m[i]] == k) & hit[m[j]]
        out.append(np.stack([m[i[ok]], m[j[ok]]], 1))
    pairs = np.concatenate(out)
    return pairs[rng.permutation(len(pairs))[:n]]


def main(args: Args) -> dict:
    data = dataset.load(args.data)
    train_runs = np.setdiff1d(data.runs(), check.held_out_runs(data))
    runs = dev_runs(train_runs, args.calib_share)
    nodes = data.nodes.astype(np.float64)
    rng = np.random.default_rng(args.seed)
    q = lambda a: {f"p{x}": float(np.percentile(a, x)) for x in (0, 10, 50, 90, 99, 100)}
    rows = {}
    for k in args.hits:
        p = steps_with_hits(data, runs, k, args.n, rng)
        t0 = time.perf_counter()
        r, _ = poke_residual(nodes[p[:, 0]], nodes[p[:, 1]], seed=args.seed)
        rows[str(k)] = {"n": int(len(p)), "residual": q(r), "step": q(curve_distance(nodes[p[:, 0]], nodes[p[:, 1]])),
                        "s": time.perf_counter() - t0}
        print(f"{k} hit(s), {len(p)} steps ({rows[str(k)]['s']:.0f} s): residual p50 {rows[str(k)]['residual']['p50']:.4f}, "
              f"p90 {rows[str(k)]['residual']['p90']:.4f}, max {rows[str(k)]['residual']['p100']:.4f}; step p50 "
              f"{rows[str(k)]['step']['p50']:.3f}", flush=True)
    result = {"command": " ".join(sys.argv), "runs": runs.tolist(), "by_hits": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_json(args.out, jsonable(result))
    return result


if __name__ == "__main__":
    main(tyro.cli(Args))
