"""Visual plans on the rope (paper §6.2, Fig. 5 and 6): Causal InfoGAN vs InfoGAN vs DCGAN, beside control plans.

    nice -n 19 .venv/bin/python benchmarks/rope_plans.py                          # runs/rope/{causal,infogan,gan}_w16_s0
    .venv/bin/python benchmarks/rope_plans.py --samples 400 --encoder search       # the paper's K and encoder
    .venv/bin/python benchmarks/rope_plans.py --runs /tmp/rt --n-tasks 4 --samples 4 --calib-pairs 30 --out /tmp/rp
    .venv/bin/python benchmarks/rope_plans.py --runs assets/models --models rope-cigan    # the shipped model
    .venv/bin/python benchmarks/rope_plans.py --runs R --models M --hallucinated 3000 --no-check-controls \
        --gate-frames 0 --no-replay            # a model's straight-line and imagined-graph plans, no controls

For `--n-tasks` (the paper: 57) start/goal pairs of the HELD-OUT runs (`cigan.rope.check.tasks`: 5–9 hits apart and
far apart as rope states), every model encodes the start and the goal (latent search, amortised or hybrid), plans by
linear interpolation in `--n-frames` codes and decodes them with the model's noise (`--noise`): the best of
`--samples` noise samples z by the causal classifier (the paper's procedure, "sampled"), or the noise path between
the encoded start's and goal's noises ("encoded", the library's default). The plans are scored two ways:

* the paper's **trajectory score**: the causal classifier's mean over consecutive pairs (the same classifier also
  picks the best of K, as in the paper — so it is an optimistic score for the generated plans);
* the **exact check** (`cigan.rope.check.check_plans`): a rope state is fitted to every frame; a plan passes when
  every frame is a rope (gate), consecutive states are within one poke, and its ends match the real start and goal
  (thresholds calibrated on real frames of the last `--calib-share` of the TRAINING runs, `check.calibrate`, with
  the other training runs as its reference: no frame of a task's run sets a threshold). The check's nearest-frame
  initialisation uses the training runs only, so real paths get no help from their own frames.

Beside the models, four control plans per task: a pixel crossfade, "stay at the start, then jump to the goal", the
real path between the two frames subsampled to the plan length, and that real path with its inner frames shuffled.
A metric counts only if it ranks the real paths above every other control; the table says whether it does. A
no-learning reference (`cigan.rope.replay.RopeReplayGraph`: the training frames as a graph whose edges the causal
classifier accepts, start and goal snapped to their nearest frames, the cheapest path of at most n_frames - 1 hops)
shows what a plan through real frames achieves. The gate's own report (`cigan.rope.bad_frames.gate_report`): the
share of held-out real frames and of frames that are not one rope (blends, doubled and broken ropes, empty frames,
noise) that pass it, with the margins.

Data: `--data`, else the first model's saved data (rope_train.py --save-data), else regenerated from its
summary.json (rope_train.py's arguments; `generate` is deterministic for one version of the simulator). Writes
under `--out`: boxplot.png (trajectory scores per method, and the check's pass rates), table.md, strips.png (a few
tasks: the real path, each model's plan, the crossfade), results.json (per-task numbers and timings).
"""

from __future__ import annotations

import json
import platform
import sys
import time
import zipfile
from dataclasses import asdict, dataclass, replace
from datetime import datetime, timezone
from pathlib import Path

import cv2
import numpy as np
import torch
import tyro

from cigan.errors import CiganError
from cigan.io import hash_checkpoint, jsonable, sha256, write_json, write_npz
from cigan.rope import check
from cigan.rope.classifier import CausalClassifier
from cigan.rope.gate_score import lower_bound as gate_lower_bound, rope_area_bound as rope_area
from cigan.rope.model import RopeAbstraction, clear_haze
from cigan.rope.refiner import FrameRefiner
from cigan.rope.tracked_check import StepTest, check_plans_tracked, data_params

NAMES = {"causal": "Causal InfoGAN", "infogan": "InfoGAN", "gan": "DCGAN"}
CONTROLS = ("real path", "crossfade", "stay then jump", "shuffled")
REFERENCE = "replay graph (no learning)"


@dataclass
class Args:
    runs: Path = Path("runs/rope")
    """Folder of benchmarks/rope_train.py run folders."""
    models: tuple[str, ...] = ("causal_w16_s0", "infogan_w16_s0", "gan_w16_s0")
    """Run folders (under --runs) whose checkpoint/ to compare. A missing one is skipped and listed in the table."""
    classifier: Path | None = None
    """Causal classifier folder; None: the first <run>/classifier of --models, else --runs/classifier_w16_s0."""
    data: Path | None = None
    """A saved RopeData folder; None: regenerate the data of the first model's summary.json."""
    n_tasks: int = 57
    """Start/goal tasks (the paper: 57)."""
    samples: int = 16
    """K, noise samples z per task, best by the classifier (the paper: 400; 16 keeps a CPU run in minutes)."""
    n_frames: int = 10
    """Frames per plan, start and goal included (the paper: 10)."""
    encoder: str = "hybrid"
    """search (the paper's latent search), amortised or hybrid (the checkpoint's encoder + a short search)."""
    hybrid_restarts: int | None = None
    """--encoder hybrid: restarts of its search, restart 0 from the encoder's code (None: the checkpoint's, 4)."""
    hybrid_steps: int | None = None
    """--encoder hybrid: Adam steps of its search (None: the checkpoint's, 50; the full search takes 200)."""
    reuse_encodings: Path | None = None
    """An earlier run's --out: each model's start and goal encodings are read from its encodings/MODEL.npz (every
    run writes them) instead of encoded again — refused, by name, unless they came from the same checkpoint, tasks
    and encoder settings. For trying planners on the latent search's ends (~50 min of encoding at w = 32) at once."""
    noise: str | None = None
    """A plan's noise z (`cigan.rope.model.NOISES`): sampled (the paper: one z per plan, best of --samples by the
    classifier) or encoded (z runs from the encoded start's noise to the goal's; --samples is then unused); None:
    each checkpoint's own (saved with it; else RopeAbstraction's default, "encoded" since 2026-12-22 — results
    before that date are "sampled", as their tables say)."""
    checkpoint: str = "checkpoint"
    """The checkpoint folder inside each run folder (checkpoint_last: G's last weights of a run with --g-ema)."""
    refiner: str | None = None
    """A frame-refiner folder inside each run folder (`benchmarks/rope_refiner.py` writes one): plans then decode
    R(G(z, s)) (`cigan.rope.refiner`); None: G's frames."""
    haze_floor: float | None = None
    """Decoded pixels dimmer than this share of full rope brightness become background (`cigan.rope.model.
    clear_haze`), in every generated plan (line, bridge, trellis, redrawn); None: each checkpoint's own (0, off,
    unless saved otherwise)."""
    spacing: str | None = None
    """Where a plan's frames fall along its path (`cigan.rope.model.SPACINGS`): code (equal steps in code space)
    or image (equal shares of the change G draws along it, `cigan.rope.retime`), for the line's plans; None: each
    checkpoint's own (code unless saved otherwise)."""
    min_pokes: int = 5
    """Tasks: fewest hits between start and goal."""
    max_pokes: int = 9
    """Tasks: most hits between start and goal (≤ n_frames - 1, so a real path needs ≤ one hit per step)."""
    min_distance: float | None = None
    """Tasks: least distance between the start and goal rope states (None: `check.tasks`' default)."""
    exact: bool = True
    """Run the exact check (about 1–2 s per plan on one CPU thread)."""
    step_test: Path | None = None
    """Check with the tracked fit, the either-fit gate and the simulator replay of every step
    (`cigan.rope.tracked_check`) at the thresholds of this file (`benchmarks/rope_subpixel.py`'s dev run writes it:
    step_test.json); None: the chamfer check (`check.check_plans`). About 1 s a frame more on one thread."""
    check_controls: bool = True
    """Also run the exact check on the control plans (about 25 minutes of the run on one thread; they do not
    depend on the models, so a run comparing models against an earlier run's controls may skip them)."""
    calib_pairs: int = 200
    """Real hits (and half as many misses) that calibrate the exact check."""
    calib_share: float = 0.2
    """Share of the training runs (the last ones) whose frames calibrate the check; the rest are its reference."""
    gate_frames: int = 60
    """Frames per kind in the gate's report (held-out real frames, blends, doubled, broken; a tenth for empty and
    noise); 0 skips it."""
    replay: bool = True
    """Plan with the no-learning reference (the replay graph over the training frames)."""
    replay_neighbours: int = 8
    """Replay graph: pixel-space nearest frames per frame that are candidate edges."""
    replay_min_score: float = 0.5
    """Replay graph: least classifier score of an edge."""
    hallucinated: int = 0
    """Also plan each model through a graph of this many imagined frames (`cigan.rope.hallucinated`, HTM; the
    replay graph's neighbours and least score; the straight line where it finds no path); 0: not."""
    trellis: int = 0
    """Also decode each model's line by the trellis of this many candidates per step, chosen by its discriminator
    (`cigan.rope.trellis`; needs the encoded noise); 0: not."""
    trellis_judge: str = "discriminator"
    """Trellis: what scores consecutive candidates — the model's discriminator, the causal classifier, a frame
    critic trained here on the training runs' frames against G's (`cigan.rope.frame_critic`), or
    critic+classifier (their log-scores summed)."""
    critic_iterations: int = 600
    """Trellis with a critic: its training iterations."""
    trellis_sigma_s: float = 0.15
    """Trellis: spread of the candidates' codes around the line."""
    trellis_sigma_z: float = 0.5
    """Trellis: spread of the candidates' noises around the noise path."""
    trellis_ends: bool = False
    """Trellis: give the ends candidates too (spread 0.05 / 0.2 around the encoded ends), each costing its pixel
    RMSE to the task's start or goal image (× 20); otherwise the ends are the encoded start and goal."""
    trellis_log_floor: float | None = None
    """Trellis: clamp the judge's log σ per transition from below (None: not)."""
    trellis_cleared: bool = False
    """Trellis: the pair judges (classifier, frame critic) score the candidates after the haze floor, as the check
    sees them; off (the runs before session 40): as G drew them. The gate always scores them after it; D (judge
    discriminator) always as drawn, as it was trained."""
    bridge: int = 0
    """Also plan each model along T's transitions: the best of this many random-walk bridges from the encoded start
    to the encoded goal (`cigan.rope.bridge`; candidate 0 the straight line; needs the encoded noise); 0: not."""
    bridge_judge: str = "discriminator"
    """Bridge: what picks the best of K — the model's pair discriminator (mean log σ(D)) or the causal classifier."""
    bridge_scale: float = 1.0
    """Bridge: its spread in steps of T's σ (1: each step spreads as one step of T; 0: the straight line)."""
    redrawn: bool = False
    """Also check each model's redraw of the real paths (a diagnostic, not a planner: every frame of the real path
    encoded by --encoder and drawn by G at its own code and noise) — can G's codes draw a real sequence of pokes?"""
    check_line: bool = True
    """Check the straight-line plans too (--no-check-line: only the trellis / bridge / graph plans, the line's
    having been checked before; the line's trajectory scores are still reported)."""
    strips: int = 4
    """Tasks drawn in strips.png."""
    seed: int = 0
    """Seeds the tasks."""
    threads: int = 1
    """torch CPU threads."""
    out: Path = Path("benchmarks/results/rope_plans")
    """Output folder."""


# ---------------------------------------------------------------------------------------------- loading
def _summary(run_dir: Path) -> dict:
    p = run_dir / "summary.json"
    return json.loads(p.read_text()) if p.is_file() else {}


def load_models(args: Args, clf: CausalClassifier) -> tuple[dict, list[str]]:
    """{run name: (RopeAbstraction, summary)} of the run folders that have a checkpoint, and the missing ones."""
    found, missing = {}, []
    for name in args.models:
        run_dir = args.runs / name
        if not (run_dir / args.checkpoint).is_dir():
            print(f"skipping {run_dir}: no {args.checkpoint}/", flush=True)
            missing.append(name)
            continue
        try:
            ab = RopeAbstraction.load(run_dir / args.checkpoint, classifier=clf, n_samples=args.samples,
                                      n_frames=args.n_frames, encoder=args.encoder,
                                      **({} if args.noise is None else {"noise": args.noise}),
                                      **({} if args.haze_floor is None else {"haze_floor": args.haze_floor}),
                                      **({} if args.spacing is None else {"spacing": args.spacing}),
                                      **{k: getattr(args, k) for k in ("hybrid_restarts", "hybrid_steps")
                                         if getattr(args, k) is not None})
            if args.refiner is not None:
                ab.refiner_ = FrameRefiner.load(run_dir / args.refiner)
        except CiganError as e:
            raise SystemExit(f"error: {e}") from None
        found[name] = (ab, _summary(run_dir))
    if not found:
        raise SystemExit(f"no checkpoint found among {', '.join(str(args.runs / m) for m in args.models)}")
    return found, missing


def find_classifier(args: Args) -> Path:
    cands = [args.classifier] if args.classifier is not None else (
        [args.runs / m / "classifier" for m in args.models] + [args.runs / "classifier_w16_s0" / "classifier"])
    for c in cands:
        if (c / "classifier.json").is_file():
            return c
    raise SystemExit("no causal classifier found (looked in " + ", ".join(map(str, cands)) + "); train one with "
                     "benchmarks/rope_train.py --classifier")


def load_data(args: Args, summary: dict):
    """The data the models were trained on, and the held-out runs (the tasks' and the calibration's)."""
    from cigan.rope import dataset

    a = summary.get("args", {})
    path = args.data
    if path is None and summary.get("data_path") and Path(summary["data_path"]).is_dir():
        path = Path(summary["data_path"])  # saved by rope_train.py --save-data
    elif path is None and a.get("data") not in (None, "None") and Path(a["data"]).is_dir():
        path = Path(a["data"])
    t0 = time.perf_counter()
    if path is not None:
        data = dataset.load(path)
    else:
        data = dataset.generate(int(a.get("n_runs", 300)), pokes_per_run=int(a.get("pokes_per_run", 30)),
                                seed=int(a.get("data_seed", 0)))
    print(f"data: {len(data)} frames, {len(data.runs())} runs ({time.perf_counter() - t0:.1f} s)", flush=True)
    held = np.asarray(summary.get("held_out_runs", []), np.int64)
    notes = []
    if len(held) == 0:
        held = check.held_out_runs(data)
        notes.append(f"the models' summary names no held-out runs: tasks come from runs {held.tolist()}, which the "
                     f"models may have been trained on")
    return data, held, notes


def cleared(ab: RopeAbstraction, frames: np.ndarray) -> np.ndarray:
    """Frames decoded outside `RopeAbstraction.decode_scored` (trellis, bridge, redraw) with the model's haze floor.
    Applied to the frames those planners chose: their judges (D, the classifier, the gate) score G's frames as
    drawn, where decode_scored's classifier scores the cleared ones."""
    return clear_haze(torch.as_tensor(frames), ab.haze_floor).numpy()


class ClearedJudge(torch.nn.Module):
    """A pair judge (o, o_next) → logit that scores the frames after a haze floor (`--trellis-cleared`)."""

    def __init__(self, judge: torch.nn.Module, floor: float) -> None:
        super().__init__()
        self.judge, self.floor = judge, floor

    def forward(self, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        return self.judge(clear_haze(a, self.floor), clear_haze(b, self.floor))


def calibration_runs(train_runs: np.ndarray, share: float) -> np.ndarray:
    """The last `share` of the training runs (at least one): the runs that calibrate the check."""
    return train_runs[-max(1, int(round(share * len(train_runs)))):]


def dev_runs(train_runs: np.ndarray, share: float) -> np.ndarray:
    """As many training runs as calibrate the check, just before them."""
    n = len(calibration_runs(train_runs, share))
    return train_runs[-2 * n:-n]


def calibrate_on_training(data, train_runs: np.ndarray, share: float, pairs: int, seed: int) -> check.Calibration:
    """The check calibrated on `calibration_runs`, the other training runs as its reference: no frame of a task's
    (held-out) run sets a threshold."""
    runs = calibration_runs(train_runs, share)
    return check.calibrate(data, runs=runs, reference=data.subset(np.setdiff1d(train_runs, runs)), n_pairs=pairs,
                           seed=seed)


# ---------------------------------------------------------------------------------------------- the reference
def plan_replay(args: Args, clf: CausalClassifier, reference, starts: np.ndarray, goals: np.ndarray, T: int):
    """The no-learning reference's plans (n, T, 64, 64), its graph's numbers and its timing. A task without a path
    gets the snapped start T-1 times and then the snapped goal (a plan the check fails as a jump), and is marked."""
    from cigan.rope.replay import RopeReplayGraph

    t0 = time.perf_counter()
    rg = RopeReplayGraph(clf, neighbours=args.replay_neighbours, min_score=args.replay_min_score).fit(reference)
    t_fit = time.perf_counter() - t0
    t0 = time.perf_counter()
    frames, paths = rg.plan_frames(starts, goals, T)
    t_plan = time.perf_counter() - t0
    s_idx, g_idx = rg.encode(starts), rg.encode(goals)
    no_path = [k for k, f in enumerate(frames) if f is None]
    for k in no_path:
        frames[k] = check.stay_then_jump(rg.frames_[s_idx[k]], rg.frames_[g_idx[k]], T)
    hops = [len(p) - 1 for p in paths if p is not None]
    info = {**rg.stats_, "neighbours": args.replay_neighbours, "min_score": args.replay_min_score,
            "no_path": no_path, "hops_median": float(np.median(hops)) if hops else None,
            "snap_rmse_median": float(np.median(np.sqrt(((starts - rg.frames_[s_idx]) ** 2).mean((1, 2))))),
            "fit_s": t_fit}
    print(f"replay graph: {info['frames']} frames, {info['edges']} of {info['candidates']} candidate edges kept "
          f"(fit {t_fit:.0f} s); {len(starts) - len(no_path)} of {len(starts)} tasks have a path of <= {T - 1} hops "
          f"(median {info['hops_median']}); plan {t_plan / len(starts):.3f} s/task", flush=True)
    return np.stack(frames), info, {"plan_s_per_task": t_plan / len(starts), "fit_s": t_fit}


# ---------------------------------------------------------------------------------------------- encodings
SEARCH_SIZES = {"search": ("restarts", "steps", "lr", "seed"),
                "hybrid": ("hybrid_restarts", "hybrid_steps", "lr", "seed"), "amortised": ()}
"""The options of RopeAbstraction that each encoder's answer depends on."""


def encoder_used(ab: RopeAbstraction, encoder: str) -> str:
    """The encoder `RopeAbstraction.encode_full` runs when asked for `encoder`: "hybrid" without a fitted
    amortised encoder falls back to the search."""
    return "search" if encoder == "hybrid" and getattr(ab, "encoder_", None) is None else encoder


def encoding_key(ab: RopeAbstraction, checkpoint: Path, encoder: str, images: np.ndarray) -> dict:
    """What a model's encodings of `images` depend on: the checkpoint's bytes, the encoder and its search sizes, the
    images' bytes."""
    used = encoder_used(ab, encoder)
    return {"checkpoint_sha256": hash_checkpoint(checkpoint).hexdigest(), "encoder": used,
            **{k: getattr(ab, k) for k in SEARCH_SIZES.get(used, ())},
            "images_sha256": sha256(np.ascontiguousarray(images, np.float32).tobytes())}


def save_encodings(path: Path, codes: dict, key: dict, seconds: float) -> None:
    write_npz(path, **{k: v.numpy() for k, v in codes.items()}, key=np.array(json.dumps(key, sort_keys=True)),
              seconds=np.float64(seconds))


def load_encodings(path: Path, key: dict) -> tuple[dict, float]:
    """`save_encodings`' codes and seconds, if `key` matches the saved one (CiganError naming the first field that
    differs otherwise, or a file that is not one)."""
    if not path.is_file():
        raise CiganError(f"--reuse-encodings: {path} not found (an earlier rope_plans.py run of this model writes it)")
    try:
        with np.load(path, allow_pickle=False) as f:
            saved = json.loads(str(f["key"]))
            codes = {k: torch.from_numpy(f[k]) for k in f.files if k not in ("key", "seconds")}
            seconds = float(f["seconds"])
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as e:
        raise CiganError(f"--reuse-encodings: {path} is not an encodings file of rope_plans.py "
                         f"({type(e).__name__}: {e})") from None
    for k, v in key.items():
        if saved.get(k) != v:
            what = {"checkpoint_sha256": "the checkpoint's bytes", "images_sha256": "the tasks' images"}.get(k, k)
            raise CiganError(f"--reuse-encodings: {path} was encoded with other {what} "
                             f"(saved {saved.get(k)!r}, this run {v!r})")
    if not {"s", "z", "rmse"} <= set(codes):
        raise CiganError(f"--reuse-encodings: {path} has no {', '.join(sorted({'s', 'z', 'rmse'} - set(codes)))}")
    return codes, seconds


# ---------------------------------------------------------------------------------------------- exact check
def make_checker(step_test: Path | None, data, seed: int = 0):
    """check.check_plans, or with a step-test file the tracked check (`cigan.rope.tracked_check`) at its
    thresholds and the data's rope parameters; same arguments either way."""
    if step_test is None:
        return check.check_plans
    st = StepTest.load(step_test)
    params = data_params(data)
    print(f"tracked check: one poke {st.one_poke:g}, replay residual {st.replay_residual:g}, {st.gate} gate "
          f"({step_test})", flush=True)
    return lambda p, s, g, ref, c: check_plans_tracked(p, s, g, ref, c, st, params, seed=seed)


def check_with_pregate(plans: np.ndarray, starts, goals, reference, cal, area: int, checker=check.check_plans
                       ) -> tuple[list, int]:
    """`checker` (check.check_plans or the tracked check, same arguments), except that a plan with a frame whose `gate_lower_bound` exceeds the gate is failed
    without fitting (the check would fail it on the gate too: its residual cannot be lower). Why: check_plans pads
    every frame of a batch to the largest bright-pixel count, so one blank or noisy frame (an untrained or collapsed
    generator) makes the fit of the whole batch ~20× slower (35 s per plan measured). Returns (verdicts, n pregated)."""
    lb = gate_lower_bound(plans.reshape(-1, *plans.shape[2:]), area).reshape(plans.shape[:2])
    off = lb > cal.gate
    bad = off.any(1)
    out: list = [None] * len(plans)
    keep = np.flatnonzero(~bad)
    if len(keep):
        for k, v in zip(keep, checker(plans[keep], starts[keep], goals[keep], reference, cal)):
            out[k] = v
    T, L = plans.shape[1], starts.shape[1]
    for k in np.flatnonzero(bad):
        t = int(np.flatnonzero(off[k])[0])
        nan = float("nan")
        out[k] = check.PlanVerdict(
            feasible=False, reason=f"frame {t} is not a rope: residual ≥ {lb[k, t]:.3f} > gate {cal.gate:.3f} for "
            f"any rope (lower bound; {int(off[k].sum())} such frames)", residual=lb[k], states=np.full((T, L, 2), nan),
            steps=np.full(T - 1, nan), to_goal=np.full(T, nan), start_error=nan, goal_error=nan,
            n_off=int(off[k].sum()), n_jumps=0, n_stays=0, n_moves=0, n_away=0)
    return out, int(bad.sum())


def save_states(path: Path, verdicts: dict[str, list]) -> None:
    """Per checked method, the states the check recovered (n, T, L, 2) float32, NaN where a plan was failed
    without a fit: what a later measure of the plans' steps reads without fitting again."""
    write_npz(path, **{m: np.stack([x.states for x in v]).astype(np.float32) for m, v in verdicts.items()})


def verdict_numbers(verdicts: list) -> dict:
    """Per plan, the numbers the check's thresholds are applied to (NaN where a plan was failed without a fit), so
    a table can be re-thresholded without re-fitting (`benchmarks/rope_check_dev.py` does so on dev tasks)."""
    f = lambda a: float(np.nanmax(a)) if np.isfinite(a).any() else float("nan")
    return {"max_step": [f(x.steps) for x in verdicts], "start_error": [x.start_error for x in verdicts],
            "goal_error": [x.goal_error for x in verdicts], "max_residual": [f(x.residual) for x in verdicts],
            "max_unexplained": [f(x.unexplained) if x.unexplained is not None else float("nan") for x in verdicts]}


# ---------------------------------------------------------------------------------------------- drawing
def to_u8(f: np.ndarray) -> np.ndarray:
    return np.clip((np.asarray(f) + 1) * 127.5, 0, 255).astype(np.uint8)


def draw_strips(rows: list[tuple[str, np.ndarray]], scale: int = 2, label_w: int = 150) -> np.ndarray:
    """Labelled rows of frames (T, 64, 64) in [-1, 1] → a BGR image (frames ×scale, 2-px gaps)."""
    cell = 64 * scale + 2
    t_max = max(len(f) for _, f in rows)
    img = np.full((len(rows) * cell + 2, label_w + t_max * cell + 2, 3), 255, np.uint8)
    for i, (label, frames) in enumerate(rows):
        y = 2 + i * cell
        for k, line in enumerate(label.split("\n")):
            cv2.putText(img, line, (4, y + 20 + 16 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
        for j, f in enumerate(frames):
            x = label_w + 2 + j * cell
            g = cv2.resize(to_u8(f), None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
            img[y:y + 64 * scale, x:x + 64 * scale] = g[..., None]
    return img


def draw_boxplot(scores: dict[str, np.ndarray], passes: dict[str, float] | None, title: str) -> np.ndarray:
    """A box plot of the trajectory scores per method (box: quartiles, line: median, whiskers: 1.5 IQR, dots:
    outliers), with the exact check's pass rate as bars in a second panel when given. OpenCV only (no matplotlib
    in the environment)."""
    names = list(scores)
    W, left, top, ph = 120 * len(names) + 90, 60, 60, 260
    H = top + 2 * ph + 180 if passes else top + ph + 50
    img = np.full((H, W, 3), 255, np.uint8)
    black, grey = (0, 0, 0), (170, 170, 170)
    font = cv2.FONT_HERSHEY_SIMPLEX
    cv2.putText(img, title, (left, 20), font, 0.5, black, 1, cv2.LINE_AA)

    def panel(y0: int, label: str):
        cv2.line(img, (left, y0), (left, y0 + ph), black, 1)
        for v in np.linspace(0, 1, 6):
            y = int(y0 + ph - v * ph)
            cv2.line(img, (left - 4, y), (W - 20, y), (230, 230, 230) if v > 0 else black, 1)
            cv2.putText(img, f"{v:.1f}", (left - 34, y + 4), font, 0.38, black, 1, cv2.LINE_AA)
        cv2.putText(img, label, (left, y0 - 22), font, 0.42, black, 1, cv2.LINE_AA)

    def xname(i: int, y: int):
        for k, part in enumerate(names[i].split(" ", 1) if len(names[i]) > 12 else [names[i]]):
            cv2.putText(img, part, (left + 20 + 120 * i, y + 16 + 14 * k), font, 0.4, black, 1, cv2.LINE_AA)

    panel(top, "trajectory score (causal classifier), one value per task")
    Y = lambda v, y0: int(round(y0 + ph - float(np.clip(v, 0, 1)) * ph))
    y0 = top
    for i, n in enumerate(names):
        v = np.asarray(scores[n], float)
        v = v[np.isfinite(v)]
        cx = left + 60 + 120 * i
        color = (180, 110, 30) if n not in CONTROLS else (60, 140, 60)
        if len(v):
            q1, med, q3 = np.percentile(v, [25, 50, 75])
            lo = v[v >= q1 - 1.5 * (q3 - q1)].min()
            hi = v[v <= q3 + 1.5 * (q3 - q1)].max()
            cv2.line(img, (cx, Y(lo, y0)), (cx, Y(q1, y0)), black, 1)
            cv2.line(img, (cx, Y(q3, y0)), (cx, Y(hi, y0)), black, 1)
            for w in (lo, hi):
                cv2.line(img, (cx - 12, Y(w, y0)), (cx + 12, Y(w, y0)), black, 1)
            cv2.rectangle(img, (cx - 30, Y(q3, y0)), (cx + 30, Y(q1, y0)), color, -1)
            cv2.rectangle(img, (cx - 30, Y(q3, y0)), (cx + 30, Y(q1, y0)), black, 1)
            cv2.line(img, (cx - 30, Y(med, y0)), (cx + 30, Y(med, y0)), (0, 0, 200), 2)
            for o in v[(v < lo) | (v > hi)]:
                cv2.circle(img, (cx, Y(o, y0)), 2, grey, -1)
        xname(i, y0 + ph)
    if passes:
        y1 = top + ph + 100
        panel(y1, "exact check: share of tasks whose plan is feasible")
        for i, n in enumerate(names):
            cx = left + 60 + 120 * i
            p = passes.get(n, float("nan"))
            if np.isfinite(p):
                cv2.rectangle(img, (cx - 30, Y(p, y1)), (cx + 30, Y(0, y1)),
                              (180, 110, 30) if n not in CONTROLS else (60, 140, 60), -1)
                cv2.putText(img, f"{100 * p:.0f}%", (cx - 16, Y(p, y1) - 6), font, 0.4, black, 1, cv2.LINE_AA)
            xname(i, y1 + ph)
    return img


# ---------------------------------------------------------------------------------------------- the benchmark
def _stats(v: np.ndarray) -> dict:
    v = np.asarray(v, float)
    return {"median": float(np.median(v)), "mean": float(v.mean()), "q1": float(np.percentile(v, 25)),
            "q3": float(np.percentile(v, 75))}


def main(args: Args) -> dict:
    torch.set_num_threads(args.threads)
    if args.refiner is not None and (args.trellis > 0 or args.bridge > 0 or args.redrawn):
        raise CiganError("--refiner applies to the straight line's plans only; --trellis, --bridge and --redrawn "
                         "decode with G alone: drop --refiner or those options")
    if args.trellis_cleared and (args.trellis == 0 or args.trellis_judge == "discriminator"):
        raise CiganError("--trellis-cleared clears the frames the trellis's classifier or critic scores: it needs "
                         "--trellis K and a --trellis-judge other than discriminator (D judges G's frames as drawn)")
    if args.bridge_judge not in ("discriminator", "classifier"):  # before minutes of encoding, not after
        raise CiganError(f"--bridge-judge must be discriminator or classifier, got {args.bridge_judge!r}")
    if args.max_pokes > args.n_frames - 1:
        print(f"note: tasks up to {args.max_pokes} hits apart but plans of {args.n_frames} frames: a real path "
              f"then needs more than one hit per step", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    clf_dir = find_classifier(args)
    clf = CausalClassifier.load(clf_dir)
    models, missing = load_models(args, clf)
    first_summary = next(iter(models.values()))[1]
    data, held, notes = load_data(args, first_summary)
    for name, (_, summ) in models.items():
        if list(summ.get("held_out_runs", held.tolist())) != held.tolist():
            notes.append(f"{name} was trained with other held-out runs than {models and next(iter(models))}")
    train_runs = np.setdiff1d(data.runs(), held)
    reference = data.subset(train_runs) if len(train_runs) else data
    T = args.n_frames

    # ------------------------------------------------------------------ tasks and control plans
    extra = {} if args.min_distance is None else {"min_distance": args.min_distance}
    tk = check.tasks(data, n=args.n_tasks, min_pokes=args.min_pokes, max_pokes=args.max_pokes, runs=held,
                     seed=args.seed, **extra)
    i_start, i_goal = tk[:, 0], tk[:, 1]
    starts, goals = data.frames[i_start], data.frames[i_goal]
    print(f"{len(tk)} tasks in held-out runs {held.tolist()}; K = {args.samples}; encoder {args.encoder}; "
          f"noise {args.noise or 'each model its own'}", flush=True)
    plans: dict[str, np.ndarray] = {
        "real path": np.stack([check.real_path(data, a, b, T)[0] for a, b in tk]),
        "crossfade": np.stack([check.crossfade(data.frames[a], data.frames[b], T) for a, b in tk]),
        "stay then jump": np.stack([check.stay_then_jump(data.frames[a], data.frames[b], T) for a, b in tk]),
        "shuffled": np.stack([check.shuffled_path(data, a, b, T, seed=args.seed + k) for k, (a, b) in enumerate(tk)]),
    }
    timing: dict[str, dict] = {}
    replay_info = None
    if args.replay:
        plans[REFERENCE], replay_info, timing[REFERENCE] = plan_replay(args, clf, reference, starts, goals, T)

    cal_cache: dict = {}

    def get_calibration() -> check.Calibration:
        """The check's calibration on the training runs, made once (the gate trellis needs it before the check)."""
        if not cal_cache:
            t0 = time.perf_counter()
            cal_cache["cal"] = calibrate_on_training(data, train_runs, args.calib_share, args.calib_pairs, args.seed)
            cal_cache["s"] = time.perf_counter() - t0
        return cal_cache["cal"]

    # ------------------------------------------------------------------ generated plans
    ends_images = np.concatenate([starts, goals])
    (args.out / "encodings").mkdir(exist_ok=True)
    keys = {name: encoding_key(ab, args.runs / name / args.checkpoint, args.encoder, ends_images)
            for name, (ab, _) in models.items()}
    reused = {} if args.reuse_encodings is None else {  # every model's refused or read before any is planned
        name: load_encodings(args.reuse_encodings / "encodings" / f"{name}.npz", key) for name, key in keys.items()}
    labels = {}
    extra_generated: list[tuple[str, str]] = []  # (model, method) of the imagined-graph plans
    hallucinated_info: dict[str, dict] = {}
    for name, (ab, summ) in models.items():
        label = NAMES.get(ab.variant, ab.variant)
        if label in labels.values():
            label = f"{label} ({name})"
        labels[name] = label
        if name in reused:
            codes, t_enc = reused[name]
            notes.append(f"{label}: start and goal encodings reused from {args.reuse_encodings} (its encoding time)")
        else:
            t0 = time.perf_counter()
            codes = ab.encode_full(ends_images, args.encoder)
            t_enc = time.perf_counter() - t0
        save_encodings(args.out / "encodings" / f"{name}.npz", codes, keys[name], t_enc)
        s = codes["s"].numpy().astype(np.float64)
        ends = ab.noise_ends(codes, len(tk))
        t0 = time.perf_counter()
        frames, best = ab.decode_scored(ab.plan(s[:len(tk)], s[len(tk):]), ends)
        t_dec = time.perf_counter() - t0
        plans[label] = np.stack(frames)
        tr = summ.get("training", {})
        used = encoder_used(ab, args.encoder)
        if used != args.encoder:
            notes.append(f"{label}: the checkpoint has no amortised encoder, so 'hybrid' encoding fell back to the "
                         f"latent search")
        timing[label] = {"encoder": used, "noise": ab.noise, "encode_s_per_image": t_enc / (2 * len(tk)),
                         "decode_s_per_plan": t_dec / len(tk),
                         "plan_s_per_task": (t_enc + t_dec) / len(tk),
                         "encode_rmse_median": float(codes["rmse"].median()),
                         "train_iterations": tr.get("iterations"), "train_s_per_iteration": tr.get("s_per_iteration"),
                         "train_wall_s": tr.get("wall_s"), "width": ab.model_.config.width,
                         "final_diversity_ratio": tr.get("final", {}).get("diversity_ratio")}
        how = f"best of {args.samples}" if ends is None else "the encoded noise path"
        print(f"{label}: encode {t_enc / (2 * len(tk)):.3f} s/image (median RMSE "
              f"{timing[label]['encode_rmse_median']:.3f}), decode {how}: {t_dec / len(tk):.3f} s/plan", flush=True)
        if args.trellis > 0:
            if ends is None:
                raise CiganError("--trellis decodes around the encoded noise path: use --noise encoded")
            from cigan.rope.model import noise_path
            from cigan.rope.trellis import trellis_decode

            judges = {"discriminator": "D", "classifier": "classifier", "critic": "frame critic",
                      "critic+classifier": "frame critic + classifier", "gate+classifier": "gate + classifier"}
            if args.trellis_judge not in judges:
                raise CiganError(f"--trellis-judge must be one of {', '.join(judges)}, got {args.trellis_judge!r}")
            judge = None if args.trellis_judge == "discriminator" else clf
            if args.trellis_judge.startswith("critic"):
                from cigan.rope.frame_critic import train_frame_critic

                t0 = time.perf_counter()
                critic, chist = train_frame_critic(ab.model_, reference.frames, iterations=args.critic_iterations,
                                                   width=ab.model_.config.width, seed=args.seed)
                chist["train_s"] = time.perf_counter() - t0
                print(f"{label}: frame critic trained in {chist['train_s']:.0f} s (last 50 steps: real "
                      f"{100 * chist['accuracy_real_last50']:.0f}% / G's {100 * chist['accuracy_fake_last50']:.0f}% "
                      f"right)", flush=True)
                judge = [critic.pair(), clf] if args.trellis_judge == "critic+classifier" else critic.pair()
            if args.trellis_cleared and judge is not None and ab.haze_floor:
                judge = [ClearedJudge(j, ab.haze_floor) for j in (judge if isinstance(judge, list) else [judge])]
            frame_cost = None
            if args.trellis_judge.startswith("gate"):  # the check's gate chooses frames: reads its reference data
                from cigan.rope.gate_score import GateScore

                cal = get_calibration()
                gate = GateScore(reference, cal)
                # the gate scores each candidate as the check will see it: after the haze floor (a hazy frame the
                # floor makes one rope would otherwise be scored off the gate, and the reverse)
                frame_cost = gate if not ab.haze_floor else (lambda f: gate(cleared(ab, f)))
            tl = f"{label}, {judges[args.trellis_judge]} trellis"
            t0 = time.perf_counter()
            out, dsc = [], []
            for k, path in enumerate(ab.plan(s[:len(tk)], s[len(tk):])):
                c = torch.as_tensor(path, dtype=torch.float32)
                zp = noise_path(torch.as_tensor(ends[0][k]), torch.as_tensor(ends[1][k]), c.shape[0])
                fr, sc = trellis_decode(ab.model_, c, zp, k=args.trellis, sigma_s=args.trellis_sigma_s,
                                        sigma_z=args.trellis_sigma_z, seed=args.seed + k,
                                        judge=judge, frame_cost=frame_cost, log_floor=args.trellis_log_floor,
                                        end_images=np.stack([starts[k], goals[k]]) if args.trellis_ends else None)
                out.append(fr)
                dsc.append(sc)
            plans[tl] = cleared(ab, np.stack(out))
            dt = time.perf_counter() - t0
            extra_generated.append((name, tl))
            timing[tl] = {"plan_s_per_task": timing[label]["plan_s_per_task"] + dt / len(tk),
                          "trellis": {"k": args.trellis, "judge": args.trellis_judge, "sigma_s": args.trellis_sigma_s,
                                      "sigma_z": args.trellis_sigma_z, "ends": args.trellis_ends,
                                      "log_floor": args.trellis_log_floor,
                                      "mean_log_judge_median": float(np.median(dsc))},
                          **{key: timing[label][key] for key in ("train_iterations", "train_s_per_iteration",
                                                                 "train_wall_s", "width")}}
            if args.trellis_judge.startswith("critic"):
                timing[tl]["critic"] = chist
            print(f"{tl}: K = {args.trellis}, median mean log σ(judge) {np.median(dsc):.3f} "
                  f"({dt / len(tk):.2f} s/plan)", flush=True)
        if args.bridge > 0:
            if ends is None:
                raise CiganError("--bridge decodes with the encoded noise path: use --noise encoded")
            from cigan.rope.bridge import bridge_decode
            from cigan.rope.model import noise_path

            bl = f"{label}, T bridge ({'D' if args.bridge_judge == 'discriminator' else 'classifier'})"
            t0 = time.perf_counter()
            out, bsc, bcodes = [], [], []
            s_t = torch.as_tensor(s, dtype=torch.float32)
            for k in range(len(tk)):
                zp = noise_path(torch.as_tensor(ends[0][k]), torch.as_tensor(ends[1][k]), T)
                fr, c, sc = bridge_decode(ab.model_, s_t[k], s_t[len(tk) + k], zp, k=args.bridge,
                                          scale=args.bridge_scale, seed=args.seed + k,
                                          judge=None if args.bridge_judge == "discriminator" else clf)
                out.append(fr)
                bsc.append(sc)
                bcodes.append(c)
            plans[bl] = cleared(ab, np.stack(out))
            dt = time.perf_counter() - t0
            extra_generated.append((name, bl))
            steps = np.linalg.norm(np.diff(np.stack(bcodes), axis=1), axis=-1)
            timing[bl] = {"plan_s_per_task": timing[label]["plan_s_per_task"] + dt / len(tk),
                          "bridge": {"k": args.bridge, "judge": args.bridge_judge, "scale": args.bridge_scale,
                                     "judge_score_median": float(np.median(bsc)),
                                     "code_step_median": float(np.median(steps))},
                          **{key: timing[label][key] for key in ("train_iterations", "train_s_per_iteration",
                                                                 "train_wall_s", "width")}}
            print(f"{bl}: K = {args.bridge}, scale {args.bridge_scale:g}, median judge score {np.median(bsc):.3f}, "
                  f"median code step {np.median(steps):.3f} ({dt / len(tk):.2f} s/plan)", flush=True)
        if args.redrawn:
            rl = f"{label}, real path redrawn (diagnostic)"
            t0 = time.perf_counter()
            real = plans["real path"]
            rc = ab.encode_full(real.reshape(-1, *real.shape[2:]), args.encoder)
            with torch.no_grad():
                G = ab.model_.generator
                was = G.training
                G.eval()
                plans[rl] = cleared(ab, G.decode_path(rc["z"].view(*real.shape[:2], -1),
                                                      rc["s"].view(*real.shape[:2], -1)).numpy().astype(np.float32))
                G.train(was)
            dt = time.perf_counter() - t0
            extra_generated.append((name, rl))
            timing[rl] = {"plan_s_per_task": dt / len(tk), "encode_rmse_median": float(rc["rmse"].median()),
                          **{key: timing[label][key] for key in ("train_iterations", "train_s_per_iteration",
                                                                 "train_wall_s", "width")}}
            print(f"{rl}: {real.shape[0] * real.shape[1]} frames encoded (median RMSE "
                  f"{timing[rl]['encode_rmse_median']:.3f}) and redrawn ({dt / len(tk):.2f} s/plan)", flush=True)
        if args.hallucinated > 0:
            from cigan.rope.hallucinated import HallucinatedRopeGraph

            hl = f"{label}, imagined graph"
            t0 = time.perf_counter()
            hg = HallucinatedRopeGraph(ab, clf, n_nodes=args.hallucinated, neighbours=args.replay_neighbours,
                                       min_score=args.replay_min_score, seed=args.seed)
            plans[hl], hinfo = hg.plan_frames(starts, goals, T, codes=codes)  # the line's encodings
            dt = time.perf_counter() - t0
            extra_generated.append((name, hl))
            hallucinated_info[hl] = hinfo
            timing[hl] = {"plan_s_per_task": dt / len(tk), **{k: timing[label][k] for k in (
                "train_iterations", "train_s_per_iteration", "train_wall_s", "width")}}
            print(f"{hl}: {hinfo['edges']} edges among {hinfo['frames']} frames; a path for "
                  f"{sum(hinfo['found'])} of {len(tk)} tasks ({dt:.0f} s)", flush=True)

    # ------------------------------------------------------------------ trajectory scores
    methods = ([labels[n] for n in models] + [m for _, m in extra_generated] + ([REFERENCE] if args.replay else [])
               + list(CONTROLS))
    scores = {m: clf.trajectory_scores(plans[m]) for m in methods}

    # ------------------------------------------------------------------ exact check
    verdicts: dict[str, list] = {}
    cal, gate = None, None
    if args.exact:
        calib_runs = calibration_runs(train_runs, args.calib_share)
        cal = get_calibration()
        t_cal = cal_cache["s"]
        area = rope_area(reference)
        print(f"calibrated on training runs {calib_runs[0]}-{calib_runs[-1]} in {t_cal:.0f} s: gate {cal.gate:.3f} RMS "
              f"and {cal.unexplained:.1f} px unexplained, one poke {cal.one_poke:.3f}, stay {cal.stay:.4f}; a rope "
              f"covers at most {area} px", flush=True)
        if args.gate_frames > 0:
            from cigan.rope import bad_frames

            t0 = time.perf_counter()
            gate = bad_frames.gate_report(data, cal, reference, n=args.gate_frames, seed=args.seed, real_runs=held)
            timing["gate_report_s"] = time.perf_counter() - t0
            for k, g in gate.items():
                print(f"gate: {k}: {100 * g['pass']:.0f}% of {g['n']} pass (margin {g['margin']:.2f})", flush=True)
        pregated = {}
        checker = make_checker(args.step_test, data, args.seed)
        for m in methods:
            if m in CONTROLS and not args.check_controls or m in labels.values() and not args.check_line:
                continue
            t0 = time.perf_counter()
            verdicts[m], pregated[m] = check_with_pregate(plans[m], data.nodes[i_start].astype(np.float64),
                                                          data.nodes[i_goal].astype(np.float64), reference, cal, area,
                                                          checker)
            dt = time.perf_counter() - t0
            timing.setdefault(m, {})["check_s_per_plan"] = dt / len(tk)
            if m == REFERENCE:  # a task without a path has no plan: its stand-in fails whatever the check says
                for k in replay_info["no_path"]:
                    verdicts[m][k] = replace(verdicts[m][k], feasible=False, reason="no path in the replay graph")
            print(f"checked {m}: {check.summary(verdicts[m])['feasible']:.0%} feasible ({dt / len(tk):.2f} s/plan; "
                  f"{pregated[m]} plans failed by the gate's lower bound without a fit)", flush=True)
        timing["calibration_s"] = t_cal

    # ------------------------------------------------------------------ results
    rows = {}
    for m in methods:
        r = {"kind": "control" if m in CONTROLS else "reference" if m == REFERENCE else "generated",
             "trajectory_score": _stats(scores[m])}
        if m in verdicts:
            v = verdicts[m]
            r["exact"] = check.summary(v)
            r["exact"]["reasons"] = _reason_counts(v)
            r["exact"]["median_goal_error"] = float(np.median([x.goal_error for x in v]))
            r["exact"]["median_max_residual"] = float(np.median([x.residual.max() for x in v]))
            r["exact"]["pregated"] = pregated[m]
        rows[m] = r
    validity = _validity(scores, verdicts)
    result = {"date": datetime.now(timezone.utc).isoformat(timespec="seconds"), "command": " ".join(sys.argv),
              "args": {k: str(v) if isinstance(v, Path) else v for k, v in asdict(args).items()},
              "machine": {"torch_threads": args.threads, "cpu": platform.processor() or platform.machine(),
                          "cuda": torch.cuda.is_available()},
              "classifier": str(clf_dir), "classifier_held_out": getattr(clf, "meta", {}).get("held_out"),
              "models": {labels[n]: str(args.runs / n) for n in models}, "missing": missing, "notes": notes,
              "held_out_runs": held.tolist(), "tasks": tk.tolist(),
              "noises": sorted({ab.noise for ab, _ in models.values()}),
              "calibration": None if cal is None else cal.to_dict(), "gate_report": gate, "replay": replay_info,
              "step_test": None if args.step_test is None or not args.exact else
              {k: v for k, v in StepTest.load(args.step_test).to_dict().items() if k != "profile"},
              "hallucinated": hallucinated_info, "methods": rows, "validity": validity, "timing": timing,
              "per_task": {m: {"trajectory_score": scores[m].tolist(),
                               **({"feasible": [x.feasible for x in verdicts[m]],
                                   "reason": [x.reason for x in verdicts[m]],
                                   **verdict_numbers(verdicts[m])} if m in verdicts else {})}
                           for m in methods}}
    write_json(args.out / "results.json", jsonable(result))
    if verdicts:
        save_states(args.out / "states.npz", verdicts)
    passes = {m: rows[m]["exact"]["feasible"] for m in methods if "exact" in rows[m]} if verdicts else None
    how = "; ".join(f"best of K={args.samples}" if n == "sampled" else "encoded noise" for n in result["noises"])
    title = f"rope: {len(tk)} tasks, {how}, {T} frames"
    cv2.imwrite(str(args.out / "boxplot.png"), draw_boxplot(scores, passes, title))
    strip_rows = []
    for k in range(min(args.strips, len(tk))):
        for m in (["real path"] + [labels[n] for n in models] + [m for _, m in extra_generated]
                  + ([REFERENCE] if args.replay else []) + ["crossfade"]):
            tag = f"task {k}: {m}" if m == "real path" else m
            extra = f"\nscore {scores[m][k]:.2f}" + (
                f", {'pass' if verdicts[m][k].feasible else 'fail'}" if m in verdicts else "")
            strip_rows.append((tag + extra, plans[m][k]))
    cv2.imwrite(str(args.out / "strips.png"), draw_strips(strip_rows))
    (args.out / "table.md").write_text(table_md(result, methods))
    print((args.out / "table.md").read_text(), flush=True)
    print(f"wrote {args.out}", flush=True)
    return result


def _reason_counts(verdicts) -> dict[str, int]:
    out: dict[str, int] = {}
    for v in verdicts:
        key = ("feasible" if v.feasible else "off gate" if v.n_off else "start" if v.reason.startswith("does not begin")
               else "goal" if v.reason.startswith("does not end") else "jump" if v.n_jumps
               else "not one poke" if "is not one poke" in v.reason else "other")
        out[key] = out.get(key, 0) + 1
    return out


def _validity(scores: dict, verdicts: dict) -> dict:
    """Does a metric rank the real paths above both other controls? Medians (scores) / pass rates (check), and
    per task the share of tasks where the real path beats the control."""
    out = {}
    real = scores["real path"]
    cs = {c: {"real_median": float(np.median(real)), "control_median": float(np.median(scores[c])),
              "real_wins_share": float(np.mean(real > scores[c]))} for c in CONTROLS[1:]}
    out["trajectory_score"] = {"valid": all(v["real_median"] > v["control_median"] for v in cs.values()), **cs}
    if all(c in verdicts for c in CONTROLS):
        pr = {m: float(np.mean([x.feasible for x in verdicts[m]])) for m in CONTROLS}
        out["exact"] = {"valid": all(pr["real path"] > pr[c] for c in CONTROLS[1:]), "pass_rates": pr}
    return out


def table_md(r: dict, methods: list[str]) -> str:
    a = r["args"]
    exact = r["calibration"] is not None
    how = "; ".join(f"best of K = {a['samples']} noise samples" if n == "sampled" else "the noise path between the "
                    "encoded ends" for n in r.get("noises", ["sampled"]))
    lines = [f"# Rope plans: {len(r['tasks'])} tasks, {how}, {a['n_frames']} frames",
             "", f"`{r['command']}` — {r['date']}, {r['machine']['torch_threads']} torch thread(s), "
             f"CUDA {'yes' if r['machine']['cuda'] else 'no'}.", "",
             f"Tasks: held-out runs {r['held_out_runs']}, {a['min_pokes']}–{a['max_pokes']} hits apart. Encoder: "
             f"{a['encoder']}. Classifier: `{r['classifier']}` (held-out accuracy "
             f"{_fmt((r.get('classifier_held_out') or {}).get('accuracy'))}; it also picks the best of K).", ""]
    head = "| method | median score | mean | IQR |"
    sep = "|---|---|---|---|"
    if exact:
        head += " exact: feasible | off gate | jumps/plan | reasons |"
        sep += "---|---|---|---|"
    head += " encode s/image | decode s/plan | train s/it (its) |"
    sep += "---|---|---|"
    lines += [head, sep]
    for m in methods:
        row, t = r["methods"][m], r["timing"].get(m, {})
        ts = row["trajectory_score"]
        cells = [m, _fmt(ts["median"]), _fmt(ts["mean"]), f"{_fmt(ts['q1'])}–{_fmt(ts['q3'])}"]
        if exact and "exact" not in row:
            cells += ["not checked", "–", "–", "–"]
        elif exact:
            e = row["exact"]
            cells += [f"{100 * e['feasible']:.0f}%", f"{100 * e['off_gate']:.0f}%" + (
                f" ({e['pregated']} by bound)" if e.get("pregated") else ""), f"{e['jumps']:.2f}",
                      ", ".join(f"{k} {v}" for k, v in sorted(e["reasons"].items()))]
        its = t.get("train_iterations")
        cells += [_fmt(t.get("encode_s_per_image")), _fmt(t.get("decode_s_per_plan")),
                  f"{_fmt(t.get('train_s_per_iteration'))} ({its})" if its else "–"]
        lines.append("| " + " | ".join(cells) + " |")
    v = r["validity"]["trajectory_score"]
    lines += ["", "A metric counts only if it ranks the real paths above the other controls:", "",
              f"- trajectory score: {'VALID' if v['valid'] else 'NOT VALID'} — real-path median "
              f"{_fmt(v['crossfade']['real_median'])} vs crossfade {_fmt(v['crossfade']['control_median'])} (real "
              f"higher on {100 * v['crossfade']['real_wins_share']:.0f}% of tasks) and stay-then-jump "
              f"{_fmt(v['stay then jump']['control_median'])} ({100 * v['stay then jump']['real_wins_share']:.0f}%) "
              f"and shuffled {_fmt(v['shuffled']['control_median'])} ({100 * v['shuffled']['real_wins_share']:.0f}%)."]
    if exact and "exact" in r["validity"]:
        e = r["validity"]["exact"]
        pr = e["pass_rates"]
        c = r["calibration"]
        lines.append(f"- exact check: {'VALID' if e['valid'] else 'NOT VALID'} — feasible: real paths "
                     f"{100 * pr['real path']:.0f}%, crossfade {100 * pr['crossfade']:.0f}%, stay-then-jump "
                     f"{100 * pr['stay then jump']:.0f}%, shuffled {100 * pr['shuffled']:.0f}%. Thresholds: gate "
                     f"{c['gate']:.3f} RMS and {c['unexplained']:.1f} px unexplained, one poke "
                     f"{c['one_poke']:.3f}, stay {c['stay']:.4f}; check {_fmt(r['timing'].get('real path', {}).get('check_s_per_plan'))} s/plan.")
    if r.get("replay"):
        rp = r["replay"]
        lines.append(f"- {REFERENCE}: {rp['frames']} training frames, {rp['edges']} edges (classifier score >= "
                     f"{rp['min_score']} among {rp['candidates']} candidates: {rp['neighbours']} pixel neighbours per "
                     f"frame and the runs' consecutive frames); {len(r['tasks']) - len(rp['no_path'])} of "
                     f"{len(r['tasks'])} tasks have a path of at most {a['n_frames'] - 1} hops (median "
                     f"{_fmt(rp['hops_median'])}); start snapped to a frame at median RMSE {_fmt(rp['snap_rmse_median'])}.")
    if r.get("gate_report"):
        c = r["calibration"]
        lines += ["", f"The gate on single frames (RMS <= {c['gate']:.3f} and unexplained <= {c['unexplained']:.1f} px; "
                  f"area >= {c['min_area']:.0f} px; real frames: hits of the held-out runs fitted as the check tracks "
                  f"a plan, from the previous frame's fit; the others from the true state of their first rope and the "
                  f"nearest training frames; margin: gate / largest real, or smallest bad / gate):", "",
                  "| frames | n | pass | pass by RMS alone | unexplained px: p1 / median / p100 | margin |",
                  "|---|---|---|---|---|---|"]
        for k, g in r["gate_report"].items():
            u = g["unexplained"]
            lines.append(f"| {k} | {g['n']} | {100 * g['pass']:.0f}% | {100 * g['pass_residual_only']:.0f}% | "
                         f"{u['p1']:.1f} / {u['p50']:.1f} / {u['p100']:.1f} | {g['margin']:.2f} |")
        lines.append("")
    if r.get("step_test"):
        st = r["step_test"]
        lines.append(f"- the check is the **tracked** one (`cigan.rope.tracked_check`): states tracked at sub-pixel "
                     f"accuracy, the {st['gate']} gate, steps and ends ≤ {st['one_poke']:g} on the tracked states "
                     f"(not the one poke above), every moving step's one-poke replay ≤ {st['replay_residual']:g} "
                     f"(chosen on dev: {st['source']}).")
    for n in r["notes"] + [f"missing run folder: {m}" for m in r["missing"]]:
        lines.append(f"- note: {n}")
    lines += ["", "Figures: `boxplot.png`, `strips.png`; per-task numbers: `results.json`.", ""]
    return "\n".join(lines)


def _fmt(x) -> str:
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "–"
    return f"{x:.3g}" if abs(x) < 1 else f"{x:.1f}"


if __name__ == "__main__":
    try:
        main(tyro.cli(Args))
    except CiganError as e:  # a bad option or input: its message, not a traceback
        raise SystemExit(f"error: {e}") from None
