"""How many of a rope model's generated frames are one rope, and how close its generated start of a real frame is.

    python benchmarks/rope_samples.py --runs assets/models --models rope-cigan --data runs/rope-data
    python benchmarks/rope_samples.py --runs runs/rope7 --models causal_w16_s0 infogan_w16_s0 --n 100

The 57-task benchmark (`benchmarks/rope_plans.py`) takes most of an hour on one CPU thread; this asks the two
questions a plan's frames fail first, in minutes, with the same exact check (`cigan.rope.check`, calibrated on the
same training runs as rope_plans.py, its calibration cached in `--calibration`):

* **samples**: codes s ~ U(-1, 1)ⁿ and noise z ~ N(0, 1) → G's frame → the check's gate (fitted from the nearest
  training frames, as the check's fallback is). The share that is one rope is the chance that a frame of an
  imagined plan passes the gate. Its ceiling, printed first: the same share for held-out real frames fitted the
  same way (a real frame that fails there fails on the fit alone; tracked from its true state, every one passes).
* **ends**: held-out real frames x (the tasks' runs) → the model's encoder (`--encoder`) → G's frame of that code:
  does it pass the gate, and is its fitted rope within one poke of x's true state — the check's "ends match"
  condition for a plan's first and last frames.

`--haze-floors 0 0.1 ...` gates the same frames once per haze floor (`cigan.rope.model.clear_haze`), and
`--pool dev` takes the real frames from the dev runs instead of the test runs, to choose such a setting on dev.

Writes `--out`/samples.json (per model: pass shares, quantiles, timing) and prints a table.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import tyro

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling benchmark's loading and pre-gate
from rope_plans import (_summary, calibrate_on_training, calibration_runs, dev_runs, gate_lower_bound,  # noqa: E402
                        load_data, rope_area)

from cigan.errors import CiganError
from cigan.io import jsonable, write_json
from cigan.rope import check
from cigan.rope.model import RopeAbstraction, clear_haze
from cigan.rope.refiner import FrameRefiner
from cigan.rope.simulator import curve_distance


@dataclass
class Args:
    runs: Path = Path("runs/rope")
    """Folder of rope_train.py run folders (each with checkpoint/ and summary.json)."""
    models: tuple[str, ...] = ("causal_w16_s0",)
    """Run folders under --runs."""
    data: Path | None = None
    """The saved RopeData folder the models were trained on; None: regenerate it from the first summary.json."""
    n: int = 100
    """Generated samples, and held-out real frames, per model."""
    encoder: str = "hybrid"
    """search, amortised or hybrid (RopeAbstraction.encode_full)."""
    checkpoint: str = "checkpoint"
    """The checkpoint folder inside each run folder (checkpoint_last: G's last weights of a run with --g-ema)."""
    refiner: str | None = None
    """A frame-refiner folder inside each run folder (`benchmarks/rope_refiner.py`): the samples and redraws are
    then R(G(z, s)); None: G's frames."""
    ends: bool = True
    """Also encode and redraw held-out real frames (needs the amortised encoder for hybrid / amortised encoding;
    --no-ends: the prior samples alone)."""
    haze_floors: tuple[float, ...] = (0.0,)
    """Haze floors (`cigan.rope.model.clear_haze`: pixels dimmer than this share of full rope brightness become
    background) applied to the same samples and redraws, one row each; 0: G's frames as drawn."""
    pool: str = "test"
    """Where the real frames come from: "test", the held-out runs (the tasks' runs); "dev", the dev runs of
    `benchmarks/rope_check_dev.py` (training runs just before the calibration runs), the reference then the other
    training runs — to choose a setting such as --haze-floors without reading the test runs."""
    calibration: Path = Path("runs/rope-calibration.json")
    """Cache of the check's calibration (made on the first run: ~2.5 min); delete it to recalibrate."""
    calib_pairs: int = 200
    calib_share: float = 0.2
    seed: int = 0
    threads: int = 1
    out: Path = Path("runs/rope-samples")


def calibration(args: Args, data, train_runs) -> check.Calibration:
    """rope_plans.py's calibration, read from `args.calibration` when it was made for the same runs and data."""
    key = {"runs": [int(r) for r in calibration_runs(train_runs, args.calib_share)], "pairs": args.calib_pairs,
           "seed": args.seed, "frames": int(len(data))}
    if args.calibration.is_file():
        saved = json.loads(args.calibration.read_text())
        if saved.get("key") == key:
            return check.Calibration(**saved["calibration"])
    cal = calibrate_on_training(data, train_runs, args.calib_share, args.calib_pairs, args.seed)
    write_json(args.calibration, jsonable({"key": key, "calibration": cal.to_dict()}))
    return cal


def gate(frames: np.ndarray, reference, cal: check.Calibration, area: int, init: np.ndarray | None = None):
    """(passes (n,), residual (n,), unexplained (n,), states (n, L, 2)) of single frames: fitted from the nearest
    reference frame (and `init` states when given), polished from the next nearest; frames whose residual cannot
    be under the gate for any rope (`gate_lower_bound`) fail without a fit."""
    n = len(frames)
    lb = gate_lower_bound(frames, area)
    ok = lb <= cal.gate
    res, unexp = lb.copy(), np.full(n, np.inf)
    states = np.full((n, reference.nodes.shape[1], 2), np.nan)
    passes = np.zeros(n, bool)
    k = np.flatnonzero(ok)
    if len(k):
        s, r, u = check.fit_frames(frames[k], reference, cal.link, [] if init is None else [init[k]])
        states[k], res[k], unexp[k] = s, r, u
        passes[k] = check.gate_passes(r, u, check.rope_area(s), cal)
    return passes, res, unexp, states


HAZE = 0.05
"""Intensity (0 background, 1 rope) below which a pixel counts as haze, not rope, in `why_not_one_rope`."""


def why_not_one_rope(frames: np.ndarray, states: np.ndarray) -> dict:
    """What the gate's two numbers are made of, for frames (n, 64, 64) and their fitted ropes (n, L, 2) (NaN:
    not fitted): the unexplained brightness split into extra (brightness no rope explains: haze, a second rope)
    and missing (rope the frame lacks: a thin, dim or broken one); the brightness as a rope (pixels at or above
    HAZE intensity, summed) and as haze (below it, summed over the background); quantiles of each."""
    ok = np.isfinite(states[:, 0, 0])
    extra, missing = check.unexplained(frames[ok], states[ok]) if ok.any() else (np.zeros(0), np.zeros(0))
    i = (np.asarray(frames, np.float64) + 1.0) / 2.0
    return {"samples_extra": q(extra), "samples_missing": q(missing),
            "samples_rope_brightness": q(np.where(i >= HAZE, i, 0.0).sum(axis=(1, 2))),
            "samples_haze_brightness": q(np.where(i < HAZE, i, 0.0).sum(axis=(1, 2)))}


def q(a: np.ndarray) -> dict:
    a = np.asarray(a, np.float64)
    a = a[np.isfinite(a)]
    return {f"p{x}": float(np.percentile(a, x)) for x in (10, 50, 90)} if len(a) else {}


def gate_generated(args: Args, cal: check.Calibration, reference, area: int, x_true: np.ndarray,
                   drawn: torch.Tensor, rec: torch.Tensor | None, codes: dict | None, floor: float) -> dict:
    """The samples' row of one model at one haze floor: prior samples `drawn` through the gate, and (when `rec`,
    G's redraws of real frames, is given) whether each redraw is one rope within one poke of the frame's true state
    `x_true`."""
    frames = clear_haze(drawn, floor).numpy()[:, 0].astype(np.float32)
    t0 = time.perf_counter()
    p_s, r_s, u_s, st_s = gate(frames, reference, cal, area)
    row = {"haze_floor": floor, "samples_pass_gate": float(p_s.mean()), "samples_residual": q(r_s),
           "samples_unexplained": q(u_s), **why_not_one_rope(frames, st_s), "gate_s": time.perf_counter() - t0,
           "n": int(args.n)}
    if rec is None:
        return row
    p_e, r_e, u_e, st_e = gate(clear_haze(rec, floor).numpy()[:, 0].astype(np.float32), reference, cal, area,
                               init=x_true)
    err = np.where(np.isfinite(st_e[:, 0, 0]), curve_distance(np.nan_to_num(st_e), x_true), np.inf)
    near = err <= cal.one_poke
    row.update({"ends_pass_gate": float(p_e.mean()), "ends_within_one_poke": float(near.mean()),
                "ends_match": float((p_e & near).mean()), "ends_error": q(err), "ends_rmse": q(codes["rmse"].numpy())})
    return row


def main(args: Args) -> dict:
    if args.pool not in ("test", "dev"):
        raise SystemExit(f"error: --pool must be test or dev, got {args.pool!r}")
    torch.set_num_threads(args.threads)
    args.out.mkdir(parents=True, exist_ok=True)
    runs = {}
    for name in args.models:
        d = args.runs / name
        if not (d / args.checkpoint).is_dir():
            raise SystemExit(f"error: {d}/{args.checkpoint} is not a rope checkpoint folder")
        runs[name] = d
    summary = _summary(next(iter(runs.values())))
    data, held, _ = load_data(args, summary)
    train_runs = np.setdiff1d(data.runs(), held)
    pool_runs = held if args.pool == "test" else dev_runs(train_runs, args.calib_share)
    reference = data.subset(np.setdiff1d(train_runs, pool_runs))
    t0 = time.perf_counter()
    cal = calibration(args, data, train_runs)
    print(f"calibration ({time.perf_counter() - t0:.0f} s): gate {cal.gate:.3f} RMS, {cal.unexplained:.1f} px, "
          f"one poke {cal.one_poke:.3f}", flush=True)
    area = rope_area(reference)
    rng = np.random.default_rng(args.seed)
    pool = data.subset(pool_runs)
    hits = np.flatnonzero(np.nan_to_num(pool.actions[:, 3]) == 1)
    real_idx = rng.choice(hits, min(args.n, len(hits)), replace=False)
    x, x_true = pool.frames[real_idx], pool.nodes[real_idx].astype(np.float64)

    out = {"command": " ".join(sys.argv), "args": {k: str(v) if isinstance(v, Path) else v for k, v in asdict(args).items()},
           "calibration": cal.to_dict(), "pool_runs": pool_runs.tolist(), "models": {}}
    # The ceiling of the samples' number: held-out real frames through the same gate, fitted the same way (from
    # their nearest reference frames, no true state). A real frame that fails here fails on the fit alone.
    p_r, r_r, u_r, st_r = gate(x, reference, cal, area)
    out["real_frames"] = {"pass_gate": float(p_r.mean()), "residual": q(r_r), "unexplained": q(u_r),
                          **{k.replace("samples_", ""): v for k, v in why_not_one_rope(x, st_r).items()}, "n": int(len(x))}
    rf = out["real_frames"]
    print(f"real frames of the {args.pool} runs through the same gate (the ceiling): one rope {100 * p_r.mean():.0f}% (residual median "
          f"{np.median(r_r):.3f}, unexplained median {np.median(u_r):.1f} px = extra {rf['extra']['p50']:.1f} + missing "
          f"{rf['missing']['p50']:.1f}; brightness as rope {rf['rope_brightness']['p50']:.0f} px, as haze "
          f"{rf['haze_brightness']['p50']:.1f} px)", flush=True)
    for name, d in runs.items():
        try:
            ab = RopeAbstraction.load(d / args.checkpoint)
            refine = FrameRefiner.load(d / args.refiner).refine if args.refiner is not None else (lambda f: f)
        except CiganError as e:
            raise SystemExit(f"error: {e}") from None
        model = ab.model_
        gen = torch.Generator().manual_seed(args.seed)
        with torch.no_grad():
            s = model.latent.sample_prior(args.n, gen)
            z = model.noise(args.n, gen)
            model.generator.eval()
            drawn = refine(model.generator.first(z, s, s))
        rec, codes, t_enc = None, None, 0.0
        if args.ends:
            t0 = time.perf_counter()
            codes = ab.encode_full(x, args.encoder)
            t_enc = time.perf_counter() - t0
            with torch.no_grad():
                s_next = codes.get("s_next", codes["s"])  # two-channel baselines: their searched s'
                rec = refine(model.generator.first(codes["z"], codes["s"], s_next))
        for floor in args.haze_floors:  # the frames drawn once, each floor applied to the same frames
            key = name if floor == 0 else f"{name}, haze floor {floor:g}"
            out["models"][key] = row = gate_generated(args, cal, reference, area, x_true, drawn, rec, codes, floor)
            row["encode_s_per_image"] = t_enc / len(x) if args.ends else None
            med = lambda k: row[k].get("p50", float("nan"))  # noqa: E731
            said = (f"{key}: samples one rope {100 * row['samples_pass_gate']:.0f}% (residual median "
                    f"{med('samples_residual'):.3f}, unexplained median {med('samples_unexplained'):.1f} px = extra "
                    f"{med('samples_extra'):.1f} + missing {med('samples_missing'):.1f}; brightness as rope "
                    f"{med('samples_rope_brightness'):.0f} px, as haze {med('samples_haze_brightness'):.1f} px)")
            if args.ends:
                said += (f"; ends: one rope {100 * row['ends_pass_gate']:.0f}%, within one poke "
                         f"{100 * row['ends_within_one_poke']:.0f}%, both {100 * row['ends_match']:.0f}% (error "
                         f"median {med('ends_error'):.3f}, encoding RMSE median {med('ends_rmse'):.3f})")
            print(said, flush=True)
    write_json(args.out / "samples.json", jsonable(out))
    return out


if __name__ == "__main__":
    main(tyro.cli(Args))
