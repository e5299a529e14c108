"""Run the decoder phase on trained rope models (`cigan.rope.decoder`) and save each as a new checkpoint.

    python benchmarks/rope_decoder.py --runs RUNS --models causal_w32_s2 --data DATA --out-name checkpoint_decoder
    python benchmarks/rope_samples.py --runs RUNS --models causal_w32_s2 --checkpoint checkpoint_decoder --pool dev
    python benchmarks/rope_plans.py --runs RUNS --models causal_w32_s2 --checkpoint checkpoint_decoder ...

G and the amortised encoder learn to redraw the training frames at the encoder's codes (Q and T frozen; D too
unless --decoder.line-weight > 0, whose term trains G and E on the line's own steps). The
frames are the training runs' less the dev runs (`rope_plans.dev_runs`), so that `rope_samples.py --pool dev`
measures the redraw of frames the phase never fitted; the held-out runs (the tasks', the check's) are never read.
Reported: the redraw RMSE at the amortised code of dev frames before and after, and the time.
"""

from __future__ import annotations

import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import tyro

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling benchmark scripts
from rope_plans import dev_runs  # noqa: E402
from rope_train import split  # noqa: E402

from cigan.errors import CiganError  # noqa: E402
from cigan.io import jsonable, write_json  # noqa: E402
from cigan.rope import dataset  # noqa: E402
from cigan.rope.decoder import DecoderConfig  # noqa: E402
from cigan.rope.model import RopeAbstraction  # noqa: E402


@dataclass
class Args:
    runs: Path = Path("runs/rope")
    models: tuple[str, ...] = ("causal_w32_s2",)
    """Run folders under --runs, each with a checkpoint and its amortised encoder."""
    data: Path = Path("runs/rope-data")
    """The saved RopeData the models were trained on."""
    checkpoint: str = "checkpoint"
    """The checkpoint folder read inside each run folder."""
    out_name: str = "checkpoint_decoder"
    """The tuned checkpoint is written to RUNS/MODEL/OUT_NAME (with decoder.json beside it)."""
    decoder: DecoderConfig = field(default_factory=DecoderConfig)
    hold_out: float = 0.2
    """Share of the runs held out (the last ones, as the training script's split)."""
    calib_share: float = 0.2
    """As rope_plans.py: the share of training runs that calibrate the check; the dev runs are as many before them."""
    eval_frames: int = 300
    """Dev frames for the redraw report."""
    seed: int = 0
    threads: int = 1


@torch.no_grad()
def redraw_rmse(ab: RopeAbstraction, frames: np.ndarray) -> float:
    """Median pixel RMSE to `frames` of G's redraw at their amortised codes (no search)."""
    codes = ab.encode_full(frames, "amortised")
    return float(np.median(codes["rmse"].numpy()))


def main(args: Args) -> dict:
    torch.set_num_threads(args.threads)
    try:
        args.decoder.validate()
        data = dataset.load(args.data)
    except CiganError as e:
        raise SystemExit(f"error: {e}") from None
    train, held = split(data, args.hold_out)
    dev = dev_runs(train.runs(), args.calib_share)
    fit_data = data.subset(np.setdiff1d(train.runs(), dev))
    dev_frames = data.frames[np.isin(data.run, dev)]
    eval_frames = dev_frames[np.random.default_rng(args.seed).permutation(len(dev_frames))[:args.eval_frames]]
    out = {}
    for name in args.models:
        ckpt, dest = args.runs / name / args.checkpoint, args.runs / name / args.out_name
        if dest.exists():
            raise SystemExit(f"error: {dest} exists: remove it or pass another --out-name")
        try:
            ab = RopeAbstraction.load(ckpt)
            before = redraw_rmse(ab, eval_frames)
            t0 = time.perf_counter()
            ab.fit_decoder(fit_data, **asdict(args.decoder))
        except CiganError as e:
            raise SystemExit(f"error: {ckpt}: {e}") from None
        secs = time.perf_counter() - t0
        after = redraw_rmse(ab, eval_frames)
        row = {"checkpoint": str(ckpt), "train_s": secs, "s_per_iteration": secs / max(args.decoder.iterations, 1),
               "dev_redraw_rmse_amortised": {"before": before, "after": after}, "eval_frames": len(eval_frames),
               "fit_runs": len(fit_data.runs()), "fit_frames": len(fit_data), "dev_runs": dev.tolist(),
               "history": ab.decoder_phase_["history"]}
        report = jsonable({"command": "python benchmarks/rope_decoder.py " + " ".join(sys.argv[1:]),
                           "args": {k: str(v) if isinstance(v, Path) else v for k, v in asdict(args).items()}, **row})
        ab.save(dest)
        write_json(dest / "decoder.json", report)
        print(f"{name}: decoder phase {args.decoder.iterations} steps in {secs:.0f} s "
              f"({row['s_per_iteration']:.2f} s/step); dev redraw RMSE at the amortised code {before:.4f} → "
              f"{after:.4f}; wrote {dest}", flush=True)
        out[name] = row
    return out


if __name__ == "__main__":
    main(tyro.cli(Args))
