"""Train a frame refiner R for rope models (`cigan.rope.refiner`) and save it beside each checkpoint.

    python benchmarks/rope_refiner.py --runs assets/models --models rope-cigan --data DATA --out-name refiner
    python benchmarks/rope_plans.py --runs assets/models --models rope-cigan --refiner refiner ...   # plans of R(G)

R is trained on the training runs only (the held-out runs, which the benchmark's tasks and the check's calibration
come from, are never read), at each training frame's amortised code, the model frozen. Reported: the pixel L1 to
held-out real frames of G's redraw at their amortised code, before and after R, and the training time.
"""

from __future__ import annotations

import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import tyro

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling benchmark scripts
from rope_train import split  # noqa: E402

from cigan.errors import CiganError  # noqa: E402
from cigan.io import jsonable  # noqa: E402
from cigan.rope import dataset  # noqa: E402
from cigan.rope.model import RopeAbstraction  # noqa: E402


@dataclass
class Args:
    runs: Path = Path("runs/rope")
    models: tuple[str, ...] = ("causal_w16_s0",)
    """Run folders under --runs, each with a checkpoint (and its amortised encoder)."""
    data: Path = Path("runs/rope-data")
    """The saved RopeData the models were trained on."""
    checkpoint: str = "checkpoint"
    hold_out: float = 0.2
    """Share of the runs held out (the last ones, as the training script's split)."""
    iterations: int = 2000
    batch: int = 32
    width: int = 16
    lr: float = 1e-3
    code_jitter: float = 0.05
    noise_jitter: float = 0.2
    loss: str = "l1"
    """"l1" or "balanced" (`cigan.rope.refiner.train_refiner`)."""
    seed: int = 0
    threads: int = 1
    eval_frames: int = 500
    """Held-out frames for the L1 report."""
    out_name: str = "refiner"
    """The refiner is written to RUNS/MODEL/OUT_NAME."""
    progress: bool = True


@torch.no_grad()
def redraw_l1(ab: RopeAbstraction, frames: np.ndarray) -> tuple[float, float]:
    """Mean pixel L1 to `frames` of G's redraw at their amortised codes, without and with the refiner."""
    model = ab.model_
    x = torch.as_tensor(frames, dtype=torch.float32)[:, None]
    codes = ab.encode_full(frames, "amortised")
    model.generator.eval()
    g = model.generator.first(codes["z"], codes["s"], codes.get("s_next", codes["s"]))  # as rope_samples.py
    r = ab.refiner_.refine(g)
    return float((g - x).abs().mean()), float((r - x).abs().mean())


def main(args: Args) -> dict:
    torch.set_num_threads(args.threads)
    try:
        data = dataset.load(args.data)
    except CiganError as e:
        raise SystemExit(f"error: {e}") from None
    train, held = split(data, args.hold_out)
    held_frames = data.frames[np.isin(data.run, held)]
    rng = np.random.default_rng(args.seed)
    eval_frames = held_frames[rng.permutation(len(held_frames))[:args.eval_frames]]
    out = {}
    for name in args.models:
        ckpt = args.runs / name / args.checkpoint
        try:
            ab = RopeAbstraction.load(ckpt)
        except CiganError as e:
            raise SystemExit(f"error: {e}") from None
        t0 = time.perf_counter()
        try:
            ab.fit_refiner(np.asarray(train.frames), iterations=args.iterations, batch=args.batch, width=args.width,
                           lr=args.lr, code_jitter=args.code_jitter, noise_jitter=args.noise_jitter, loss=args.loss, seed=args.seed,
                           progress=args.progress)
        except CiganError as e:
            raise SystemExit(f"error: {ckpt}: {e}") from None
        train_s = time.perf_counter() - t0
        before, after = redraw_l1(ab, eval_frames)
        row = {"train_s": train_s, "s_per_iteration": train_s / max(args.iterations, 1),
               "held_out_l1_redraw": before, "held_out_l1_refined": after, "eval_frames": len(eval_frames),
               "train_frames": len(train.frames), "history": ab.refiner_history_}
        meta = {"command": "python benchmarks/rope_refiner.py " + " ".join(sys.argv[1:]), "args": {k: str(v) if isinstance(v, Path) else v for k, v in asdict(args).items()},
                "checkpoint": str(ckpt), **{k: v for k, v in row.items() if k != "history"}}
        path = ab.refiner_.save(args.runs / name / args.out_name, meta=jsonable(meta))
        print(f"{name}: refiner trained in {train_s:.0f} s ({row['s_per_iteration']:.3f} s/iteration); held-out L1 "
              f"of G's redraw {before:.4f} → refined {after:.4f}; wrote {path}", flush=True)
        out[name] = row
    return out


if __name__ == "__main__":
    main(tyro.cli(Args))
