"""Train a rope image model (Causal InfoGAN / InfoGAN / DCGAN, Appendix B.2) and, optionally, the causal classifier.

    .venv/bin/python benchmarks/rope_train.py                                # the small default (1,500 iterations)
    .venv/bin/python benchmarks/rope_train.py --variant infogan --iterations 300 --n-runs 40
    .venv/bin/python benchmarks/rope_train.py --classifier --iterations 0                    # classifier only
    .venv/bin/python benchmarks/rope_train.py --data runs/rope-data --width 32 --seed 1 --out runs/rope
    .venv/bin/python benchmarks/rope_train.py --data runs/rope-data --width 32 --seed 1 --out runs/rope --resume
                                                # finish that run if it was cut off after the GAN (summary "partial")

Data: `--data` (a file written by cigan.rope.dataset.save) or a fresh `cigan.rope.dataset.generate(n_runs, ...)`.
The last --hold-out share of the runs is kept out of all training (benchmarks/rope_plans.py takes its tasks from
those runs). The model is trained by `cigan.rope.model.train_rope` (the project's one loop, `fit_pairs`) with the
`rope_config` preset. Writes, under `--out`/<variant>_w<width>_s<seed>/ (classifier_w<classifier width>_s<seed>/
with --iterations 0):
  checkpoint/        model.safetensors + config.json (RopeAbstraction.save; the amortised encoder as extras)
  checkpoint_last/   with --g-ema: the same for G's last weights (the average is in checkpoint/)
  classifier/        classifier.safetensors + classifier.json (with --classifier) and its report in summary.json
  grids/it_XXXXXX.png  every --grid-every iterations: one row per code dimension (s_d from -1 to 1, the others and
                     z fixed), then random generated pairs (o above o'), then real pairs
  plans.png          a few decoded plans between real frames (after training)
  tb/                TensorBoard: losses, T's σ, sample diversity (mode-collapse check), timing
  summary.json       the arguments (so the data can be regenerated), held-out runs, seconds per iteration, losses,
                     diversity, encoding times (on held-out frames), classifier report
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
import tyro

from cigan.errors import CiganError
from cigan.io import jsonable, write_json
from cigan.rope.classifier import CausalClassifier, ClassifierConfig, train_classifier
from cigan.rope.model import RopeAbstraction, rope_config, train_rope


@dataclass
class Args:
    variant: str = "causal"
    """causal | infogan | gan."""
    width: int = 16
    """DCGAN width w (the paper: 64)."""
    iterations: int | None = None
    """Training iterations (an upper bound when --minutes is given); None: rope_config's (1,500). 0: no GAN
    training."""
    minutes: float | None = None
    """Stop the GAN training after this many minutes of wall time (checked every --log-every iterations; the
    encoder, the classifier and the evaluation come on top)."""
    seed: int = 0
    """Training seed."""
    data: Path | None = None
    """A saved RopeData file; None: generate one."""
    n_runs: int = 300
    """Runs to generate when --data is not given."""
    pokes_per_run: int = 30
    """Pokes per generated run."""
    data_seed: int = 0
    """Seed of the generated data."""
    save_data: bool = False
    """Also save the data (all runs, `cigan.rope.dataset.save`) under the run folder as data/, so that
    benchmarks/rope_plans.py reads the exact frames even if the simulator changes later."""
    hold_out: float = 0.2
    """Share of the runs (the LAST ones, as `cigan.rope.check.held_out_runs`) that neither the GAN, its encoder nor
    the classifier see; benchmarks/rope_plans.py draws its start/goal tasks and the check's calibration from them.
    0: train on everything."""
    out: Path = Path("runs/rope")
    """Output folder (a sub-folder per variant / width / seed)."""
    grid_every: int = 500
    """Write a sample grid every this many iterations (a multiple of --log-every)."""
    log_every: int = 50
    """Log losses, σ and diversity every this many iterations."""
    threads: int = 1
    """torch CPU threads."""
    batch: int = 64
    """Minibatch size."""
    code_dim: int | None = None
    """Size of the code s (None: the preset's 7, the paper's)."""
    mi_weight: float | None = None
    """Override rope_config's mutual-information weight (0.1)."""
    posterior_log_var: str | None = None
    """Override rope_config's fixed log σ² of Q ("learned": Q's own output, the released code)."""
    instance_noise: float | None = None
    """Override rope_config's instance noise (std on D's inputs, annealed to 0)."""
    instance_noise_iterations: int | None = None
    """Override the iterations over which the instance noise falls to 0."""
    real_label: float | None = None
    """Override D's target for real pairs (one-sided label smoothing)."""
    coverage_weight: float | None = None
    """Override rope_config's weight of the reconstruction-through-Q term (`TrainConfig.coverage_weight`)."""
    coverage_trains_q: bool | None = None
    """Override whether that term's gradient also trains Q (an autoencoder through Q)."""
    coverage_samples: int | None = None
    """Override the noise samples z per real pair of that term (the nearest one is pulled)."""
    g_ema: float | None = None
    """Override rope_config's decay of G's weight average (0: off); with it, G's last weights are saved too, as
    checkpoint_last/ with an encoder of their own (the same model as a run without the average: the average takes
    nothing from the training's random stream), to compare the two."""
    image_output: str | None = None
    """Override rope_config's output layer of G: tanh or clamped."""
    g_upsample: str | None = None
    """Override rope_config's upsampling layers of G: transposed or resize (nearest ×2, then a 3×3 convolution)."""
    d_norm: str | None = None
    """Override rope_config's normalisation of D: batch or spectral (spectral normalisation, no batch norm)."""
    gan_loss: str | None = None
    """Override rope_config's adversarial loss: bce or hinge."""
    net_resolution: int | None = None
    """Override rope_config's resolution of the networks: 64 or 32 (frames stay 64×64)."""
    augment_translation: float | None = None
    """Override rope_config's DiffAugment shift of D's inputs (share of the image; DiffAugment: 0.125)."""
    augment_cutout: float | None = None
    """Override rope_config's DiffAugment cutout of D's inputs (share of the side; DiffAugment: 0.5)."""
    encoder_iterations: int = 1500
    """Iterations of the amortised encoder after training (0: none); not counted in --minutes."""
    classifier: bool = False
    """Also train and save the causal classifier on the same data (held-out runs reported)."""
    classifier_iterations: int = 3000
    """Classifier training iterations (not counted in --minutes)."""
    classifier_width: int = 16
    """Classifier width (the paper: 64)."""
    eval_images: int = 8
    """Frames to encode after training for the timing of latent search / amortised encoding; half of them are the
    starts and half the goals of a few plans (fewer than 2: no plans)."""
    progress: bool = True
    """Show progress bars."""
    resume: bool = False
    """Finish a run whose GAN was trained but whose encoder, classifier or evaluation were not (its summary.json
    still says "partial", e.g. the machine went away): G is read from its checkpoint/, not retrained. The other
    arguments must name the same run (variant, width, seed, data, ...); only --threads and --progress may differ."""


RESUME_FREE = ("resume", "threads", "progress")
"""Arguments that may differ between a run and its --resume."""


PARTIAL = "GAN trained; encoder, classifier and evaluation not done yet (finish with --resume)"


def args_json(args: Args) -> dict:
    """The arguments as summary.json holds them (paths as strings), so --resume compares like with like."""
    return {k: str(v) if isinstance(v, Path) else v for k, v in asdict(args).items()}


def resumable(run_dir: Path, args: Args) -> dict:
    """The summary.json of a run that --resume can finish, or a clear error saying why not."""
    path = run_dir / "summary.json"
    if not path.is_file() or not (run_dir / "checkpoint" / "config.json").is_file():
        raise CiganError(f"{run_dir}: no summary.json and checkpoint/ to resume (train it first, without --resume)")
    previous = json.loads(path.read_text())
    if "partial" not in previous or "training" not in previous:
        raise CiganError(f"{path}: the run is complete (no \"partial\" field): nothing to resume")
    if (run_dir / "checkpoint_last").exists() or (previous["args"].get("g_ema") or 0) > 0:
        raise CiganError(f"{run_dir}: a run with --g-ema cannot be resumed (G's last weights were not saved)")
    now = args_json(args)
    differ = [f"{k}: the run had {previous['args'].get(k)!r}, got {now[k]!r}" for k in now
              if k not in RESUME_FREE and previous["args"].get(k) != now[k]]
    if differ:
        raise CiganError(f"{path}: --resume must name the same run; " + "; ".join(differ))
    return previous


def load_data(args):
    """The data named by args (`data`, or `n_runs`, `pokes_per_run`, `data_seed`): a saved folder or a fresh
    `generate` (deterministic, so benchmarks/rope_plans.py regenerates the same frames from summary.json)."""
    from cigan.rope import dataset

    t0 = time.perf_counter()
    data = dataset.load(args.data) if args.data is not None else dataset.generate(
        args.n_runs, pokes_per_run=args.pokes_per_run, seed=args.data_seed)
    print(f"data: {len(data)} frames, {len(np.unique(data.run))} runs, {len(data.pairs(1, moved_only=True))} moved "
          f"one-poke pairs ({time.perf_counter() - t0:.1f} s)", flush=True)
    return data


def split(data, hold_out: float):
    """(training data, held-out run ids): the last `hold_out` share of the runs is held out (check.held_out_runs)."""
    from cigan.rope.check import held_out_runs

    if hold_out <= 0:
        return data, np.zeros(0, np.int64)
    held = held_out_runs(data, hold_out)
    train_runs = np.setdiff1d(data.runs(), held)
    if len(train_runs) < 2:
        raise SystemExit(f"--hold-out {hold_out} leaves {len(train_runs)} training run(s) of {len(data.runs())}: "
                         f"generate more runs")
    return data.subset(train_runs), held


def _tile(rows: list[np.ndarray]) -> np.ndarray:
    """Rows of frames in [-1, 1] (each (k, 64, 64)) → a uint8 image with 2-px gaps, upscaled ×2."""
    k = max(len(r) for r in rows)
    img = np.full((len(rows) * 66 + 2, k * 66 + 2), 128, np.uint8)
    for i, row in enumerate(rows):
        for j, f in enumerate(row):
            img[2 + 66 * i:66 + 66 * i, 2 + 66 * j:66 + 66 * j] = np.clip((f + 1) * 127.5, 0, 255).astype(np.uint8)
    return cv2.resize(img, None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST)


@torch.no_grad()
def sample_grid(model, real_o: np.ndarray, real_o_next: np.ndarray, cols: int = 8) -> np.ndarray:
    """Latent traversals (one row per code dimension), generated pairs, real pairs."""
    G = model.generator
    was = G.training
    G.eval()
    gen = torch.Generator().manual_seed(7)
    d = model.latent.dim
    s0 = model.latent.sample_prior(1, gen)
    z0 = model.noise(1, gen)
    values = torch.linspace(-1, 1, cols)
    rows = []
    for k in range(d):
        s = s0.repeat(cols, 1)
        s[:, k] = values
        rows.append(G.first(z0.repeat(cols, 1), s, s)[:, 0].numpy())
    s, s_next = model.sample_codes(cols, 1.0, gen)
    o, o_next = G(model.noise(cols, gen), s, s_next)
    rows += [o[:, 0].numpy(), o_next[:, 0].numpy(), real_o[:cols], real_o_next[:cols]]
    G.train(was)
    return _tile(rows)


def train_config(args: Args):
    """The preset (`rope_config`) with this run's overrides; validated, so a bad option fails before anything is
    written."""
    return rope_config(args.variant, width=args.width, seed=args.seed, iterations=args.iterations,
                       log_every=args.log_every, batch=args.batch, num_threads=args.threads,
                       **({} if args.mi_weight is None else {"mi_weight": args.mi_weight}),
                       **({} if args.posterior_log_var is None else {"posterior_log_var": (
                           None if args.posterior_log_var == "learned" else float(args.posterior_log_var))}),
                       **{k: getattr(args, k) for k in ("instance_noise", "instance_noise_iterations",
                                                        "real_label", "coverage_weight", "coverage_samples",
                                                        "coverage_trains_q", "g_ema", "image_output", "g_upsample", "d_norm", "gan_loss",
                                                        "net_resolution", "augment_translation",
                                                        "augment_cutout", "code_dim")
                          if getattr(args, k) is not None})


def main(args: Args) -> dict:
    torch.set_num_threads(args.threads)
    if args.iterations is None:
        args.iterations = rope_config(args.variant).iterations
    config = train_config(args) if args.iterations > 0 else None  # validated before the run folder is made
    run_dir = args.out / (f"{args.variant}_w{args.width}_s{args.seed}" if args.iterations > 0
                          else f"classifier_w{args.classifier_width}_s{args.seed}")
    previous = resumable(run_dir, args) if args.resume else None  # checked before anything is read or written
    (run_dir / "grids").mkdir(parents=True, exist_ok=True)
    full = load_data(args)
    data_path = None
    if args.save_data:
        from cigan.rope import dataset

        if (run_dir / "data").exists():
            raise SystemExit(f"{run_dir / 'data'} exists: remove it or drop --save-data")
        data_path = dataset.save(full, run_dir / "data")
    data, held = split(full, args.hold_out)
    print(f"training on {len(data.runs())} runs ({len(data)} frames), {len(held)} runs held out", flush=True)
    pairs = data.pairs(1, moved_only=True)
    pick = np.random.default_rng(0).choice(len(pairs), 8, replace=False)
    real_o, real_o_next = data.frames[pairs[pick, 0]], data.frames[pairs[pick, 1]]
    summary: dict = {"args": args_json(args),
                     "cuda_available": torch.cuda.is_available(), "torch_threads": args.threads,
                     "note": "fit_pairs trains on the CPU (its torch.Generator is a CPU one); no GPU timing",
                     "held_out_runs": held.tolist(), "train_runs": data.runs().tolist(),
                     "data_path": None if data_path is None else str(data_path)}

    ab = None
    if previous is not None:
        summary["training"] = previous["training"]
        summary["resumed"] = "GAN read from checkpoint/ (trained by the first run); the rest done by --resume"
        ab = RopeAbstraction.load(run_dir / "checkpoint")  # load sets progress=False
        print(f"resumed {run_dir}: G of {summary['training'].get('iterations')} iterations read", flush=True)
    elif args.iterations > 0:
        deadline = None if args.minutes is None else time.perf_counter() + 60 * args.minutes
        t_start = time.perf_counter()
        t_cb = [0.0]

        def callback(model, it, losses):
            t0 = time.perf_counter()
            if it % args.grid_every < args.log_every:
                cv2.imwrite(str(run_dir / "grids" / f"it_{it:06d}.png"), sample_grid(model, real_o, real_o_next))
            if not all(np.isfinite(v) for v in losses.values()):
                print(f"iteration {it}: non-finite losses {losses}", flush=True)
                return False
            t_cb[0] += time.perf_counter() - t0
            if it % (10 * args.log_every) == 0 and not args.progress:
                print(f"{it}: " + " ".join(f"{k}={v:.3f}" for k, v in losses.items()), flush=True)
            return deadline is None or time.perf_counter() < deadline

        model = train_rope(data, config, log_dir=run_dir / "tb", progress=args.progress, callback=callback)
        done = model.history["iteration"][-1] if model.history["iteration"] else 0
        wall = time.perf_counter() - t_start
        cv2.imwrite(str(run_dir / "grids" / f"it_{done:06d}.png"), sample_grid(model, real_o, real_o_next))
        summary["training"] = {"iterations": done, "wall_s": wall, "s_per_iteration": wall / max(done, 1),
                               "s_per_iteration_excluding_logging": (wall - t_cb[0]) / max(done, 1),
                               "final": {k: v[-1] for k, v in model.history.items() if v}}
        print(f"trained {done} iterations in {wall:.0f} s: {wall / max(done, 1):.3f} s/iteration", flush=True)
        ab = RopeAbstraction.from_model(model, progress=False)
        ab.save(run_dir / "checkpoint")  # now, and again with the encoder: a slow tail never leaves nothing
        write_json(run_dir / "summary.json", jsonable({**summary, "partial": PARTIAL}))
    if ab is not None:
        if args.encoder_iterations > 0:
            t0 = time.perf_counter()
            ab.fit_encoder(data.frames, iterations=args.encoder_iterations)
            summary["encoder"] = {"train_s": time.perf_counter() - t0,
                                  "final": {k: v[-1] for k, v in ab.encoder_history_.items()}}
        ab.save(run_dir / "checkpoint")
        last = None if previous is not None else getattr(model, "last_generator_state", None)
        if last is not None:  # G's last weights beside their average, with an encoder of their own
            averaged = {k: v.clone() for k, v in model.generator.state_dict().items()}
            model.generator.load_state_dict(last)
            ab_last = RopeAbstraction.from_model(model, progress=False)
            if args.encoder_iterations > 0:
                ab_last.fit_encoder(data.frames, iterations=args.encoder_iterations)
            ab_last.save(run_dir / "checkpoint_last")
            model.generator.load_state_dict(averaged)

    clf = None
    if args.classifier:
        t0 = time.perf_counter()
        clf, report = train_classifier(data, ClassifierConfig(width=args.classifier_width,
                                                              iterations=args.classifier_iterations,
                                                              num_threads=args.threads), progress=args.progress)
        report["train_s"] = time.perf_counter() - t0
        clf.save(run_dir / "classifier", meta={"held_out": report.get("held_out"),
                                               "score_vs_pokes": report.get("score_vs_pokes")})
        report.pop("history", None)
        summary["classifier"] = report
        print("classifier held-out:", json.dumps(report.get("held_out")), "\nscore vs pokes:",
              json.dumps(report.get("score_vs_pokes")), flush=True)

    if ab is not None and args.eval_images > 0:
        summary["encoding"] = evaluate(ab, full.subset(held) if len(held) else data, clf, args, run_dir)
    write_json(run_dir / "summary.json", jsonable(summary))
    print(f"wrote {run_dir}", flush=True)
    return summary


def evaluate(ab: RopeAbstraction, data, clf: CausalClassifier | None, args: Args, run_dir: Path) -> dict:
    """Encoding times and errors (search / amortised / hybrid), and a few plans between real frames (of `data`: the
    held-out runs when there are any)."""
    rng = np.random.default_rng(1)
    idx = rng.choice(len(data), min(args.eval_images, len(data)), replace=False)
    x = data.frames[idx]
    out = {}
    for method in ("search", "amortised", "hybrid"):
        if method != "search" and getattr(ab, "encoder_", None) is None:
            continue
        t0 = time.perf_counter()
        enc = ab.encode_full(x, method)
        out[method] = {"s_per_image": (time.perf_counter() - t0) / len(x), "rmse_mean": float(enc["rmse"].mean())}
    # reference: RMSE between consecutive real frames and between unrelated frames
    p = data.pairs(1, moved_only=True)[:256]
    out["real_consecutive_rmse"] = float(np.sqrt(((data.frames[p[:, 0]] - data.frames[p[:, 1]]) ** 2).mean((1, 2))).mean())
    out["unrelated_rmse"] = float(np.sqrt(((x - data.frames[rng.choice(len(data), len(x))]) ** 2).mean((1, 2))).mean())
    # plans between random real frames (eval_images // 2 tasks), and control plans scored by the classifier
    ab.classifier = clf
    n_tasks = len(idx) // 2
    if n_tasks == 0:  # one frame makes no start/goal pair: timings only
        return out
    starts, goals = data.frames[idx[:n_tasks]], data.frames[idx[n_tasks:2 * n_tasks]]
    t0 = time.perf_counter()
    codes_a, codes_b = ab.encode(starts), ab.encode(goals)
    plans, scores = ab.decode_scored(ab.plan(codes_a, codes_b))
    out["plan_s_per_task"] = (time.perf_counter() - t0) / len(plans)
    out["plan_scores"] = scores.tolist()
    rows = []
    for a, pl, b in zip(starts, plans, goals):
        rows.append(np.concatenate([a[None], pl, b[None]]))
    cv2.imwrite(str(run_dir / "plans.png"), _tile(rows))
    if clf is not None:
        w = np.linspace(0, 1, ab.n_frames)[:, None, None]
        cross = np.stack([(1 - w) * a + w * b for a, b in zip(starts, goals)]).astype(np.float32)
        static = np.stack([np.concatenate([np.repeat(a[None], ab.n_frames - 1, 0), b[None]]) for a, b in
                           zip(starts, goals)]).astype(np.float32)
        out["control_scores"] = {"crossfade": clf.trajectory_scores(cross).tolist(),
                                 "stay_then_jump": clf.trajectory_scores(static).tolist()}
    return out


if __name__ == "__main__":
    try:
        main(tyro.cli(Args))
    except CiganError as e:  # a bad option (e.g. --code-dim 0): its message, not a traceback
        raise SystemExit(f"error: {e}") from None
