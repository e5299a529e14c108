"""How much latent search does a rope model's encoding need? Restarts × steps against the error they reach, on dev.

    .venv/bin/python benchmarks/rope_encoding_budget.py --runs /work/rope/runs/w32code24 --models causal_w32_s1 \
        --data /work/rope/data --images 12 --out benchmarks/results/rope_encoding_budget/w32code24_seed1

A plan's first and last frames are G's redrawing of the encoded start and goal, so the exact check's ends pass
only when the encoding is tight; the paper's latent search (16 random restarts × 200 Adam steps here) is tight but
costs ~25 s an image at w = 32 on this CPU, the hybrid default (restart 0 from the amortised encoder, 4 × 50) is
ten times cheaper and looser. One long search per model answers every smaller budget at once: restart 0 starts
from the amortised encoder, restarts 1… from the prior, and because Adam is elementwise and the loss a sum, each
restart moves as if it were searched alone (`cigan.rope.model.latent_search`'s `record_at`). So from one
`--restarts` × `--steps` search this reads, for R restarts (restart 0 and R - 1 random) after S steps, the best
RMSE per image; for the paper's kind (random restarts only); and for successive halving (all R restarts for k
steps, then the best m of them to S), each with its cost in image-steps (R·S, or R·k + m·(S - k)).

Frames: `--images` random frames of the dev runs (the training runs just before the check's calibration runs,
`rope_plans.dev_runs`), so nothing here is tuned on the tasks' held-out runs. Writes results.json, table.md and
budget.png (best RMSE against image-steps) under `--out`. Not a timed test: the timing is the search's own.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import tyro

sys.path.insert(0, str(Path(__file__).parent))
from rope_plans import _summary, dev_runs  # noqa: E402  (benchmarks/ is not a package)

from cigan.errors import CiganError
from cigan.io import jsonable, write_atomic, write_json
from cigan.rope import check, dataset
from cigan.rope.model import RopeAbstraction, _frames_tensor, latent_search


@dataclass
class Args:
    runs: Path = Path("runs/rope")
    """Folder of rope_train.py runs."""
    models: list[str] = field(default_factory=lambda: ["causal_w32_s1"])
    """Run names under --runs (each needs checkpoint/ with the amortised encoder)."""
    checkpoint: str = "checkpoint"
    data: Path = Path("runs/rope/data")
    """The rope data the models were trained on (`cigan data rope`)."""
    images: int = 12
    """Dev frames to encode per model."""
    restarts: int = 16
    """Restarts of the one long search (restart 0 from the amortised encoder)."""
    steps: int = 400
    """Steps of the one long search."""
    record: list[int] | None = None
    """Steps at which every restart's error is read (0: the starting codes; restart 0's is the amortised encoder's);
    None: 0, 25, 50, 100, 200, 400 up to --steps. --steps itself is always read."""
    calib_share: float = 0.2
    """As rope_plans.py: the share of training runs that calibrate the check; the dev runs are as many before them."""
    seed: int = 0
    threads: int = 1
    out: Path = Path("benchmarks/results/rope_encoding_budget")


def budgets(trace: np.ndarray, record: list[int]) -> list[dict]:
    """Rows {kind, restarts, steps, image_steps, rmse_mean, rmse_median} from a trace (len(record), n, r) of
    per-restart RMSEs. Kinds: "seeded" (restart 0 + R - 1 random: the hybrid encoder), "random" (restarts 1..R:
    the paper's search), "halving" (all restarts for k steps, then the best m by their error at k, to the end)."""
    _, n, r = trace.shape
    rows = []

    def row(kind, R, S, cost, best, **extra):
        rows.append({"kind": kind, "restarts": R, "steps": S, "image_steps": cost, "rmse_mean": float(best.mean()),
                     "rmse_median": float(np.median(best)), **extra})

    sizes = [R for R in (1, 2, 4, 8, 16, 32, 64) if R <= r]
    for j, S in enumerate(record):
        for R in sizes:
            row("seeded", R, S, R * S, trace[j, :, :R].min(1))
            if R < r:
                row("random", R, S, R * S, trace[j, :, 1:R + 1].min(1))
    S, last = record[-1], trace[-1]
    for j, k in enumerate(record[:-1]):
        if k == 0:
            continue
        order = np.argsort(trace[j], axis=1)  # each image's restarts, best first at step k
        for m in (1, 2, 4):
            if m < r:
                keep = order[:, :m]
                row("halving", r, S, r * k + m * (S - k), np.take_along_axis(last, keep, 1).min(1), prune_at=k, keep=m)
    return rows


def main(args: Args) -> dict:
    torch.set_num_threads(args.threads)
    asked = [k for k in (0, 25, 50, 100, 200, 400) if k <= args.steps] if args.record is None else args.record
    rec = sorted(set(asked) | {args.steps})
    if rec[0] < 0 or rec[-1] > args.steps:
        raise CiganError(f"--record must lie in [0, --steps={args.steps}], got {args.record}")
    data = dataset.load(args.data)
    out = {"args": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}, "models": {}}
    for name in args.models:
        run = args.runs / name
        if not (run / args.checkpoint).is_dir():
            raise CiganError(f"{run / args.checkpoint}: not found (train it with benchmarks/rope_train.py)")
        ab = RopeAbstraction.load(run / args.checkpoint)
        if getattr(ab, "encoder_", None) is None:
            raise CiganError(f"{run / args.checkpoint}: no amortised encoder (rope_train.py --encoder-iterations)")
        summ = _summary(run)
        held = np.asarray(summ.get("held_out_runs", []), np.int64)
        if len(held) == 0:
            held = check.held_out_runs(data)
        dev = dev_runs(np.setdiff1d(data.runs(), held), args.calib_share)
        pool = np.flatnonzero(np.isin(data.run, dev))
        if len(pool) == 0:
            raise CiganError(f"--data {args.data}: no dev runs ({len(data.runs())} runs, {len(held)} held out, "
                             f"--calib-share {args.calib_share}): it needs more training runs")
        idx = np.random.default_rng(args.seed).choice(pool, min(args.images, len(pool)), replace=False)
        x = _frames_tensor(data.frames[idx])
        with torch.no_grad():
            init = ab.encoder_(x)
        t0 = time.perf_counter()
        res = latent_search(ab.model_, x, restarts=args.restarts, steps=args.steps, lr=ab.lr, init=init,
                            seed=args.seed, record_at=tuple(rec))
        secs = time.perf_counter() - t0
        trace = res["trace"].numpy()
        per_step = secs / (len(idx) * args.restarts * max(args.steps, 1))
        rows = budgets(trace, rec)
        for r in rows:
            r["s_per_image"] = r["image_steps"] * per_step
        out["models"][name] = {"dev_runs": dev.tolist(), "frames": idx.tolist(), "search_s": secs,
                               "s_per_image_step": per_step, "rows": rows, "trace": trace}
        print(f"{name}: {len(idx)} dev frames, {args.restarts} × {args.steps} in {secs:.0f} s "
              f"({1e3 * per_step:.2f} ms an image-step)", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "results.json", jsonable(out))
    text = table(out)
    write_atomic(args.out / "table.md", text.encode())
    figure(out, args.out / "budget.png")
    print(text)
    return out


def table(out: dict) -> str:
    lines = []
    for name, m in out["models"].items():
        lines += [f"## {name} ({len(m['frames'])} dev frames; {1e3 * m['s_per_image_step']:.2f} ms an image-step)", "",
                  "| kind | restarts | steps | prune at / keep | image-steps | s an image | RMSE mean | RMSE median |",
                  "|---|---|---|---|---|---|---|---|"]
        order = lambda r: (r["kind"], r["restarts"], r["steps"], r.get("prune_at", 0), r.get("keep", 0))
        for r in sorted(m["rows"], key=order):
            pk = f"{r['prune_at']} / {r['keep']}" if "prune_at" in r else ""
            lines.append(f"| {r['kind']} | {r['restarts']} | {r['steps']} | {pk} | {r['image_steps']} | "
                         f"{r['s_per_image']:.1f} | {r['rmse_mean']:.3f} | {r['rmse_median']:.3f} |")
        lines.append("")
    return "\n".join(lines)


def figure(out: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(out["models"]), figsize=(6 * len(out["models"]), 4), squeeze=False)
    for ax, (name, m) in zip(axes[0], out["models"].items()):
        for kind, mark in (("seeded", "o"), ("random", "s"), ("halving", "^")):
            rs = [r for r in m["rows"] if r["kind"] == kind and r["image_steps"] > 0]
            ax.scatter([r["image_steps"] for r in rs], [r["rmse_mean"] for r in rs], marker=mark, label=kind, s=18)
        ax.set_xscale("log")
        ax.set(title=name, xlabel="image-steps (restarts × steps)", ylabel="best RMSE, mean over frames")
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    try:
        main(tyro.cli(Args))
    except CiganError as e:
        raise SystemExit(f"error: {e}")
