"""The rope (image) explorer's logic, with no viser in sight.

`cigan explore --domain rope:CHECKPOINT` opens a `RopeAbstraction` checkpoint (`RopeAbstraction.save`'s folder).
What every tab shares is a `RopeWorld`:

* the **data** — `--rope-data DIR`, else the data the checkpoint's training run saved or recorded (the folder
  layout of benchmarks/rope_train.py: CHECKPOINT/../summary.json and CHECKPOINT/../data), else `generate(40 runs)`
  with a fixed seed (`find_data` says which, in words the panel shows);
* a **sample** of whole runs (at most `max_points` frames), encoded once; a 3D PCA (scikit-learn) of their codes is
  the latent view, scaled into a cube of half-size `HALF`;
* the **verdict** of a plan: the exact check when the data has ground-truth rope states — its gate's thresholds
  calibrated once, in the background, on `calib_pairs` real pairs of the held-out runs; with a step test beside the
  checkpoint (`step_test.json`, `find_step_test`) the **tracked** check the benchmark reports
  (`cigan.rope.tracked_check`: sub-pixel tracked states, every moving step replayed through the simulator; about
  1 s a frame), else the chamfer check (`cigan.rope.check`) — otherwise only the causal classifier's score (when a
  classifier is found beside the checkpoint).

Each tab owns a `RopeTab` (start and goal frame, the plan, its verdict): the first pick is the start, the second
the goal, which plans (`RopeWorld.plan`: encode both frames with the model's own encoder, interpolate the codes,
decode with the model's noise) and is judged (`RopeWorld.judge`). Every phase is timed.
"""

from __future__ import annotations

import json
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cigan.errors import CiganError
from explorer.colouring import palette, ramp

HALF = 0.9
"""The latent cloud is scaled into a cube of this half-size."""
DEFAULT_RUNS = 40
"""Runs generated when the checkpoint records no data."""
DEFAULT_SEED = 0
COLOUR_BY = ("run", "step")
ENCODE_WITH = ("model's own", "cloud codes")
"""How a plan's start and goal frames become codes: the model's own encoder (its `encode`), or the codes of the
sample the latent view shows (computed once; the path then starts and ends exactly at the picked points)."""


# ----------------------------------------------------------------------------------------------- images
def to_uint8(frames: np.ndarray, scale: int = 1) -> np.ndarray:
    """Frames (..., H, W) in [-1, 1] → RGB uint8 (..., H·scale, W·scale, 3) (viser needs three channels)."""
    g = np.clip((np.asarray(frames, np.float32) + 1.0) * 127.5 + 0.5, 0, 255).astype(np.uint8)
    if scale > 1:
        g = g.repeat(scale, axis=-2).repeat(scale, axis=-1)
    return np.repeat(g[..., None], 3, axis=-1)


def strip(frames: np.ndarray, *, per_row: int = 5, scale: int = 2, gap: int = 2, fill: int = 128) -> np.ndarray:
    """Frames (T, H, W) in [-1, 1] as one RGB uint8 grid of `per_row` columns, `gap` pixels of grey between."""
    frames = np.asarray(frames)
    T, H, W = frames.shape
    cols = min(per_row, T)
    rows = -(-T // cols)
    h, w = H * scale, W * scale
    out = np.full((rows * (h + gap) + gap, cols * (w + gap) + gap, 3), fill, np.uint8)
    tiles = to_uint8(frames, scale)
    for t in range(T):
        r, c = divmod(t, cols)
        out[gap + r * (h + gap):gap + r * (h + gap) + h, gap + c * (w + gap):gap + c * (w + gap) + w] = tiles[t]
    return out


def own_encoding(model, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(s, z) of one frame (64, 64) by the model's own encoder, encoded alone: the latent search draws its random
    restarts for the whole batch at once, so a frame's encoding would otherwise depend on the frames beside it (and
    on its row); a batch buys no speed here (0.84 s a frame alone or among 64, measured on the shipped model)."""
    enc = model.encode_full(np.asarray(frame)[None])
    return enc["s"][0].numpy(), enc["z"][0].numpy()


# ----------------------------------------------------------------------------------------------- sources
@dataclass
class Sources:
    """Where the model's companions came from, in words for the panel."""

    data: str
    classifier: str


def find_classifier(checkpoint: Path):
    """A causal classifier beside the checkpoint (CHECKPOINT/classifier or CHECKPOINT/../classifier), or None."""
    from cigan.rope.classifier import CausalClassifier

    for c in (checkpoint / "classifier", checkpoint.parent / "classifier"):
        if (c / "classifier.json").is_file():
            return CausalClassifier.load(c), f"causal classifier from `{c}`"
    return None, "no causal classifier beside the checkpoint: plans decode one noise sample, no classifier score"


def find_step_test(checkpoint: Path):
    """The tracked check's thresholds beside the checkpoint (CHECKPOINT/step_test.json or
    CHECKPOINT/../step_test.json, `cigan.rope.tracked_check.StepTest.save`'s file), or None: then the plans are
    judged by the chamfer check. A file that is there but unreadable is an error that names it."""
    from cigan.rope.tracked_check import StepTest

    for p in (checkpoint / "step_test.json", checkpoint.parent / "step_test.json"):
        if p.is_file():
            return StepTest.load(p), p
    return None, None


def _summary(checkpoint: Path) -> dict:
    p = checkpoint.parent / "summary.json"
    if not p.is_file():
        return {}
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError):
        return {}


def find_data(checkpoint: Path, data_dir: Path | None = None, *, default_runs: int = DEFAULT_RUNS):
    """(RopeData, a sentence saying where it came from): `data_dir`, else the training run's saved data, else a
    regeneration with the training run's recorded seed and pokes per run (at most `default_runs` runs), else
    `generate(default_runs, seed=DEFAULT_SEED)`."""
    from cigan.rope import dataset

    if data_dir is not None:
        if not Path(data_dir).is_dir():
            raise CiganError(f"--rope-data {str(data_dir)!r} is not a folder")
        return dataset.load(data_dir), f"data from `{data_dir}` (--rope-data)"
    summary = _summary(checkpoint)
    for cand in (summary.get("data_path"), checkpoint.parent / "data"):
        if cand and (Path(cand) / "rope.json").is_file():
            return dataset.load(cand), f"the training run's saved data `{cand}`"
    args = summary.get("args", {})
    if "data_seed" in args and args.get("data") in (None, "None"):
        n, ppr, seed = int(args.get("n_runs", default_runs)), int(args.get("pokes_per_run", 30)), int(args["data_seed"])
        k = min(n, default_runs)
        return (dataset.generate(k, pokes_per_run=ppr, seed=seed),
                f"generated {k} runs of {ppr} pokes with the training run's recorded data seed {seed} (it trained on "
                f"{n} runs; a smaller generation with the same seed is not a subset of them)")
    return (dataset.generate(default_runs, seed=DEFAULT_SEED),
            f"no data recorded with the checkpoint: generated {default_runs} runs of 30 pokes (seed {DEFAULT_SEED})")


def sample_runs(run: np.ndarray, max_points: int, seed: int = 0) -> np.ndarray:
    """Indices of whole runs, in random order of runs, until `max_points` frames (at least one run); sorted."""
    runs = np.unique(run)
    order = np.random.default_rng(seed).permutation(runs)
    pick, n = [], 0
    for r in order:
        m = np.flatnonzero(run == r)
        if pick and n + len(m) > max_points:
            break
        pick.append(m)
        n += len(m)
    return np.sort(np.concatenate(pick))


def spread(points: np.ndarray, k: int, seed: int = 0) -> np.ndarray:
    """k indices of `points` spread out (farthest-point sampling), for thumbnails that do not pile up."""
    n = len(points)
    if k >= n:
        return np.arange(n)
    chosen = [int(np.random.default_rng(seed).integers(n))]
    d = np.linalg.norm(points - points[chosen[0]], axis=1)
    for _ in range(k - 1):
        i = int(np.argmax(d))
        chosen.append(i)
        d = np.minimum(d, np.linalg.norm(points - points[i], axis=1))
    return np.array(chosen)


BILLBOARD_WXYZ = (float(np.cos(np.pi / 4)), float(np.sin(np.pi / 4)), 0.0, 0.0)
"""Images stand upright facing -y (+90° about x: the image's x stays x, its y turns to +z). With identity wxyz viser
puts image row 0 at local -y, so images are flipped upside down (`upright`) before being sent."""


def upright(img: np.ndarray) -> np.ndarray:
    """An image array as it must be sent to stand upright with `BILLBOARD_WXYZ`."""
    return np.ascontiguousarray(img[::-1])


def hit_thumbnail(origin, direction, centres: np.ndarray, half: float) -> int | None:
    """Index of the nearest upright square (centre, half-size `half`, in a plane y = const, facing -y) that the
    ray passes through, or None."""
    o, d = np.asarray(origin, np.float64), np.asarray(direction, np.float64)
    if abs(d[1]) < 1e-12:
        return None
    c = np.asarray(centres, np.float64)
    t = (c[:, 1] - o[1]) / d[1]
    hit = o[None] + t[:, None] * d[None]
    inside = (t > 0) & (np.abs(hit[:, 0] - c[:, 0]) <= half) & (np.abs(hit[:, 2] - c[:, 2]) <= half)
    if not inside.any():
        return None
    k = np.flatnonzero(inside)
    return int(k[np.argmin(t[k])])


# ----------------------------------------------------------------------------------------------- plans
@dataclass
class RopePlan:
    """One planned walkthrough between two data frames, with its verdict once judged."""

    i_start: int
    i_goal: int
    """Data indices of the start and goal frames."""
    codes: np.ndarray
    """(T, code_dim) the interpolated codes."""
    frames: np.ndarray
    """(T, 64, 64) generated frames in [-1, 1]."""
    points: np.ndarray
    """(T, 3) the codes in the latent view (the PCA of the sample)."""
    score: float
    """The causal classifier's trajectory score of the chosen noise sample (NaN without a classifier)."""
    timing: dict[str, float]
    """Seconds: encode, decode, (check)."""
    verdict: str = "not judged yet"
    feasible: bool | None = None
    """The exact check's answer; None when there is none (no ground truth, or not judged yet)."""

    def timing_text(self) -> str:
        parts = [f"{k} {1000 * v:.0f} ms" for k, v in self.timing.items()]
        return ", ".join(parts)


class RopeWorld:
    """What every tab shares: the model, the data, the encoded sample and its PCA, the check's calibration."""

    def __init__(self, model, data, *, sources: Sources | None = None, max_points: int = 600, n_thumbs: int = 30,
                 calib_pairs: int = 100, seed: int = 0, calibrate: bool = True, fit: dict | None = None,
                 checkpoint: Path | None = None, step_test=None) -> None:
        self.model, self.data = model, data
        self.step_test = step_test
        """`cigan.rope.tracked_check.StepTest`: plans are judged by the tracked check at its thresholds; None: by
        the chamfer check (`cigan.rope.check.check_plan`)."""
        self.sources = sources or Sources("data given in code", "classifier given in code"
                                          if model.classifier is not None else "no causal classifier")
        self.seed = seed
        self.fit = dict(fit or {})
        """Options of the check's rope fit (`cigan.rope.check.fit_states`), for calibration and check alike; empty:
        the check's own defaults."""
        t0 = time.perf_counter()
        self.index = sample_runs(data.run, max_points, seed)
        """(M,) data indices of the sampled frames (whole runs)."""
        self.encoding = "amortised" if getattr(model, "encoder_", None) is not None else "search"
        self.codes = self._encode_sample(data.frames[self.index])
        from sklearn.decomposition import PCA

        k = min(3, self.codes.shape[1], len(self.codes))
        self.pca = PCA(n_components=k, random_state=seed).fit(self.codes)
        raw = self._pca3(self.codes)
        self.centre = raw.mean(0)
        self.scale = HALF / max(float(np.abs(raw - self.centre).max()), 1e-9)
        self.points = self.project(self.codes)
        """(M, 3) the sample in the latent view."""
        self.explained = self.pca.explained_variance_ratio_
        self.thumb_rows = spread(self.points, n_thumbs, seed)
        """Rows of the sample shown as thumbnails in the latent view."""
        self.encode_seconds = time.perf_counter() - t0
        self.own: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        """{data index: (s, z)} the model's own encodings known so far: those saved beside the checkpoint for this
        sample (`explorer.rope_encodings`), then every frame a click encoded."""
        if checkpoint is not None:
            from explorer import rope_encodings

            self.own.update(rope_encodings.load(checkpoint, model, data.frames[self.index], self.index))
        self.lock = threading.Lock()
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="rope-calibrate")
        self.calibration: Future | None = None
        self.check_note = ("no exact check: the data has no ground-truth rope states (a user's folder); "
                           + ("the causal classifier's score stands in" if model.classifier is not None
                              else "and no classifier: no verdict"))
        if data.nodes is not None and data.actions is not None and calibrate:
            if step_test is None:
                self.check_note = (f"exact check (cigan.rope.check), thresholds calibrated on up to {calib_pairs} "
                                   f"real pokes of the last 20% of the runs")
            else:
                self.check_note = (
                    f"tracked exact check (cigan.rope.tracked_check, the benchmark's judge): the gate calibrated on "
                    f"up to {calib_pairs} real pokes of the last 20% of the runs; each frame's rope tracked at "
                    f"sub-pixel, every step within one poke ({step_test.one_poke:g}) and replayed through the "
                    f"simulator to ≤ {step_test.replay_residual:g}; about 1 s a frame")
            self.calibration = self._pool.submit(self._calibrate, calib_pairs)

    # ------------------------------------------------------------------ the latent view
    def _encode_sample(self, frames: np.ndarray, chunk: int = 256) -> np.ndarray:
        """Codes of the sample: the amortised encoder when the checkpoint has one (milliseconds), else a short
        latent search (2 restarts × 40 steps: slow on a CPU for hundreds of frames)."""
        out = []
        for s in range(0, len(frames), chunk):
            if self.encoding == "amortised":
                out.append(self.model.encode_full(frames[s:s + chunk], "amortised")["s"].numpy())
            else:
                from cigan.rope.model import latent_search

                out.append(latent_search(self.model.model_, frames[s:s + chunk], restarts=2, steps=40,
                                         seed=self.seed)["s"].numpy())
        return np.concatenate(out).astype(np.float64)

    def _pca3(self, codes: np.ndarray) -> np.ndarray:
        p = self.pca.transform(np.atleast_2d(codes))
        return np.pad(p, ((0, 0), (0, 3 - p.shape[1])))

    def project(self, codes: np.ndarray) -> np.ndarray:
        """Codes (n, code_dim) → latent-view points (n, 3) float32."""
        return ((self._pca3(codes) - self.centre) * self.scale).astype(np.float32)

    def colours(self, mode: str) -> np.ndarray:
        """(M, 3) uint8 colours of the sample: by run (a palette) or by step in the run (viridis)."""
        if mode == "run":
            runs, inv = np.unique(self.data.run[self.index], return_inverse=True)
            return palette(len(runs))[inv]
        if mode == "step":
            st = self.data.step[self.index]
            return ramp(st, 0, max(int(st.max()), 1))
        raise CiganError(f"colour by must be one of {', '.join(COLOUR_BY)}, got {mode!r}")

    def thumbnail(self, i: int, scale: int = 1) -> np.ndarray:
        """Data frame i as RGB uint8."""
        return to_uint8(self.data.frames[i], scale)

    def nearest(self, origin, direction, max_dist: float = 0.06) -> int | None:
        """The data index of the sampled frame nearest the click ray (within `max_dist` of it, in front)."""
        d = np.asarray(direction, np.float64)
        d = d / np.linalg.norm(d)
        rel = self.points.astype(np.float64) - np.asarray(origin, np.float64)
        tp = rel @ d
        perp = np.linalg.norm(rel - tp[:, None] * d, axis=1)
        perp[tp <= 0] = np.inf
        # Among the points near the ray, the one closest to the camera (what the user sees in front).
        near = np.flatnonzero(perp < max_dist)
        if len(near) == 0:
            return None
        j = near[np.argmin(tp[near] + 2.0 * perp[near])]
        return int(self.index[j])

    def pick_ray(self, origin, direction, *, thumb_half: float | None = None, max_dist: float = 0.06) -> int | None:
        """The data frame a click ray selects: the nearest thumbnail it passes through (when `thumb_half`, the
        thumbnails' half-size, is given: they are shown), else the sampled point nearest the ray."""
        if thumb_half is not None and len(self.thumb_rows):
            k = hit_thumbnail(origin, direction, self.points[self.thumb_rows], thumb_half)
            if k is not None:
                return int(self.index[self.thumb_rows[k]])
        return self.nearest(origin, direction, max_dist)

    def describe(self, i: int) -> str:
        return f"frame {i} (run {int(self.data.run[i])}, step {int(self.data.step[i])})"

    # ------------------------------------------------------------------ plan and judge
    def plan(self, i_start: int, i_goal: int, encode_with: str = ENCODE_WITH[0]) -> RopePlan:
        """Encode the two data frames (`ENCODE_WITH`), interpolate the codes, decode by the model's noise
        (`cigan.rope.model.NOISES`: the best of K, or the path between the encoded ends' noises; the cloud's codes
        keep no noise, so with them a plan always decodes the best of K)."""
        m = self.model
        t0 = time.perf_counter()
        ends = None
        if encode_with == ENCODE_WITH[1]:
            codes = self.codes[np.searchsorted(self.index, [i_start, i_goal])]
        elif encode_with == ENCODE_WITH[0]:
            enc = self.own_encodings([i_start, i_goal])
            codes = enc["s"].numpy().astype(np.float64)
            ends = m.noise_ends(enc, 1)
        else:
            raise CiganError(f"encode_with must be one of {', '.join(ENCODE_WITH)}, got {encode_with!r}")
        path = m.plan(codes[:1], codes[1:])[0]
        t1 = time.perf_counter()
        frames, scores = m.decode_scored([path], ends)
        t2 = time.perf_counter()
        return RopePlan(int(i_start), int(i_goal), path, frames[0], self.project(path), float(scores[0]),
                        {"encode": t1 - t0, "decode": t2 - t1})

    def own_encodings(self, indices) -> dict:
        """`encode_full`'s {"s", "z"} of data frames by the model's own encoder: known ones from `own`, the rest
        encoded now and remembered. Each frame is encoded alone (`own_encoding`), so that its encoding is the same
        whichever frames it is clicked with, and the same as the saved one."""
        import torch

        indices = [int(i) for i in indices]
        with self.lock:
            todo = sorted({i for i in indices if i not in self.own})
        for i in todo:
            row = own_encoding(self.model, self.data.frames[i])
            with self.lock:
                self.own[i] = row
        with self.lock:
            rows = [self.own[i] for i in indices]
        return {"s": torch.from_numpy(np.stack([r[0] for r in rows])),
                "z": torch.from_numpy(np.stack([r[1] for r in rows]))}

    def _calibrate(self, n_pairs: int):
        from cigan.rope.check import calibrate

        t0 = time.perf_counter()
        cal = calibrate(self.data, n_pairs=n_pairs, seed=self.seed, **self.fit)
        self.calibrate_seconds = time.perf_counter() - t0
        return cal

    def calibration_ready(self) -> bool:
        return self.calibration is not None and self.calibration.done()

    def judge(self, plan: RopePlan, timeout: float | None = None) -> RopePlan:
        """Set plan.verdict (and .feasible): the exact check when calibrated (waits for the calibration up to
        `timeout` seconds), else the classifier's score, else nothing to say."""
        score = "" if not np.isfinite(plan.score) else (f"causal classifier score {plan.score:.3f} (mean over "
                                                         f"consecutive pairs; it also chose the noise sample)")
        if self.calibration is None:
            plan.verdict = score or "no verdict: no ground-truth rope states and no causal classifier"
            return plan
        try:
            cal = self.calibration.result(timeout)
        except TimeoutError:
            plan.verdict = "exact check: still calibrating" + (f"; {score}" if score else "")
            return plan
        except Exception as e:  # a failed calibration must not take the tab down
            plan.verdict = f"exact check unavailable ({e})" + (f"; {score}" if score else "")
            return plan
        t0 = time.perf_counter()
        start, goal = self.data.nodes[plan.i_start], self.data.nodes[plan.i_goal]
        if self.step_test is not None:
            from cigan.rope.tracked_check import check_plans_tracked, data_params

            (v,) = check_plans_tracked(plan.frames[None], start[None], goal[None], self.data, cal, self.step_test,
                                       data_params(self.data), seed=self.seed, **self.fit)
        else:
            from cigan.rope.check import check_plan

            v = check_plan(plan.frames, start, goal, self.data, cal, **self.fit)
        plan.timing["check"] = time.perf_counter() - t0
        plan.feasible = bool(v.feasible)
        plan.verdict = (v.reason if v.feasible else f"infeasible: {v.reason}") + (f"; {score}" if score else "")
        return plan

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)


# ----------------------------------------------------------------------------------------------- per tab
@dataclass
class RopeTab:
    """One browser tab's choices: colour-by, thumbnails on/off, the picked frames and their plan."""

    colour_by: str = "run"
    show_thumbnails: bool = True
    encode_with: str = ENCODE_WITH[0]
    start: int | None = None
    goal: int | None = None
    plan: RopePlan | None = None
    message: str = "Click a frame (a point or a thumbnail) for the start."
    generation: int = 0
    """Bumped by every pick: a plan that finishes after a newer pick is dropped."""
    lock: threading.RLock = field(default_factory=threading.RLock, repr=False, compare=False)

    def clear(self) -> None:
        with self.lock:
            self.start, self.goal, self.plan = None, None, None
            self.generation += 1
            self.message = "Click a frame (a point or a thumbnail) for the start."

    def pick(self, world: RopeWorld, i: int | None) -> str:
        """Take data frame i as the start, or as the goal once a start is set; returns "ignored", "start" or
        "goal" (the caller then plans)."""
        with self.lock:
            if i is None:
                return "ignored"
            self.generation += 1
            if self.start is None or self.goal is not None:
                self.start, self.goal, self.plan = int(i), None, None
                self.message = f"Start: {world.describe(i)}. Now click a goal frame."
                return "start"
            self.goal = int(i)
            self.message = f"Start {world.describe(self.start)} → goal {world.describe(i)}: planning …"
            return "goal"

    def plan_now(self, world: RopeWorld, *, judge: bool = True, timeout: float | None = None) -> RopePlan | None:
        """Plan the current start → goal (outside the lock: it takes a while) and keep it unless a newer pick
        came meanwhile; then judge it. Returns the plan kept, or None."""
        with self.lock:
            gen, a, b, how = self.generation, self.start, self.goal, self.encode_with
        if a is None or b is None:
            return None
        p = world.plan(a, b, how)
        with self.lock:
            if gen != self.generation:
                return None
            self.plan = p
            self.message = f"Start {world.describe(a)} → goal {world.describe(b)}."
        if judge:
            world.judge(p, timeout)
        return p
