"""Intervals for the rope benchmark's pass rates that respect how its tasks cluster: resample runs, not tasks.

    python benchmarks/rope_intervals.py                      # the committed results named in SOURCES
    python benchmarks/rope_intervals.py --out benchmarks/results/rope_intervals.md
    python benchmarks/rope_intervals.py --judge tracked --out benchmarks/results/rope_intervals_tracked.md
    python benchmarks/rope_intervals.py --judge tracked --recipe w32-code24-floor \
        --out benchmarks/results/rope_intervals_w32code24_floor.md \
        --figure benchmarks/results/rope_intervals_w32code24_floor.png

The 57 tasks of `benchmarks/rope_plans.py` come from few held-out runs (17 of 60: a task needs 5–9 hits and ≥ 0.25
between its ends), and tasks of one run overlap, so they pass or fail together. Each interval here is a 95%
percentile bootstrap over the runs: draw the runs with replacement, keep all their tasks, recompute the rate. A
model's seeds were checked on the same tasks, so their mean is resampled with the same runs (paired), and so is
the difference between two models' means. Reads `per_task.feasible` and `tasks` of each results.json (all must
share one task list) and writes a markdown table, with each seed's median trajectory score (the causal
classifier's) where the results hold it.

`--judge tracked` reads the verdicts of the tracked check (`cigan.rope.tracked_check`, the current judge;
TRACKED_SOURCES): the models' `benchmarks/rope_plans.py --step-test` runs, and the controls from the test run of
`benchmarks/rope_subpixel.py` at the thresholds of the step-test file (dev's choice; their trajectory scores from
a `rope_plans.py` run on the same tasks).
"""

from __future__ import annotations

import io
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import tyro

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling benchmark scripts
from rope_subpixel import stored_passes  # noqa: E402

from cigan.errors import CiganError  # noqa: E402
from cigan.io import write_atomic  # noqa: E402

RESULTS = Path(__file__).parent / "results"
FRAMES_PER_RUN = 31
"""Frames a run of the benchmark's data holds (30 pokes + the first frame): a task's run is its start frame // 31."""
SOURCES = {  # (label, seed): (results folder under benchmarks/results, method name in it)
    ("Causal InfoGAN", 0): ("rope_plans_resize/seed0_encoded", "Causal InfoGAN"),
    ("Causal InfoGAN", 1): ("rope_plans_resize/seed1_encoded", "Causal InfoGAN"),
    ("Causal InfoGAN", 2): ("rope_plans_resize/seed2_encoded", "Causal InfoGAN"),
    ("InfoGAN", 0): ("rope_plans_resize/seed0_encoded", "InfoGAN"),
    ("InfoGAN", 1): ("rope_plans_resize/infogan_seed1_encoded", "InfoGAN"),
    ("InfoGAN", 2): ("rope_plans_resize/infogan_seed2_encoded", "InfoGAN"),
    ("DCGAN", 0): ("rope_plans_resize/dcgan_seed0_encoded", "DCGAN"),
    ("DCGAN", 1): ("rope_plans_resize/dcgan_seed1_encoded", "DCGAN"),
    ("DCGAN", 2): ("rope_plans_resize/dcgan_seed2_encoded", "DCGAN"),
    ("real path (control)", 0): ("rope_plans_gate", "real path"),
    ("shuffled (control)", 0): ("rope_plans_gate", "shuffled"),
    ("crossfade (control)", 0): ("rope_plans_gate", "crossfade"),
    ("stay then jump (control)", 0): ("rope_plans_gate", "stay then jump"),
    ("replay graph (no learning)", 0): ("rope_plans_gate", "replay graph (no learning)"),
}
CONTROLS_TRACKED = "rope_subpixel_gate/test"
"""The controls under the tracked check: the test run of benchmarks/rope_subpixel.py (fits and replays saved)."""
TRACKED_SOURCES = {  # (label, seed): (folder, method[, folder whose per_task holds the method's trajectory scores])
    ("Causal InfoGAN", 0): ("rope_plans_tracked/seed0_encoded", "Causal InfoGAN"),
    ("Causal InfoGAN", 1): ("rope_plans_tracked/seed1_encoded", "Causal InfoGAN"),
    ("Causal InfoGAN", 2): ("rope_plans_tracked/seed2_encoded", "Causal InfoGAN"),
    ("InfoGAN", 0): ("rope_plans_tracked/infogan_seed0_encoded", "InfoGAN"),
    ("InfoGAN", 1): ("rope_plans_tracked/infogan_seed1_encoded", "InfoGAN"),
    ("InfoGAN", 2): ("rope_plans_tracked/infogan_seed2_encoded", "InfoGAN"),
    ("DCGAN", 0): ("rope_plans_tracked/dcgan_seed0_encoded", "DCGAN"),
    ("DCGAN", 1): ("rope_plans_tracked/dcgan_seed1_encoded", "DCGAN"),
    ("DCGAN", 2): ("rope_plans_tracked/dcgan_seed2_encoded", "DCGAN"),
    ("real path (control)", 0): (CONTROLS_TRACKED, "real path", "rope_plans_tracked/seed2_with_replay"),
    ("shuffled (control)", 0): (CONTROLS_TRACKED, "shuffled", "rope_plans_tracked/seed2_with_replay"),
    ("crossfade (control)", 0): (CONTROLS_TRACKED, "crossfade", "rope_plans_tracked/seed2_with_replay"),
    ("stay then jump (control)", 0): (CONTROLS_TRACKED, "stay then jump", "rope_plans_tracked/seed2_with_replay"),
    ("replay graph (no learning)", 0): ("rope_plans_tracked/seed2_with_replay", "replay graph (no learning)"),
}
MODELS = ("Causal InfoGAN", "InfoGAN", "DCGAN")
SEARCH = "Causal InfoGAN, latent search"
SEARCH_PAIR = "Causal InfoGAN, hybrid, the latent search's seeds"
"""The hybrid encoder's plans of the very seeds the latent search has: their difference pairs G with itself."""
SEARCH_SEEDS = (0, 1)
"""The seeds whose latent-search checks exist."""
W32_SEEDS = (0, 1, 2)
"""The recipe's Causal InfoGAN seeds, checked with both hybrid encoders: "Causal InfoGAN" (4 × 50) pairs LONG's G
with itself."""
LONG = "Causal InfoGAN, hybrid 2 × 400"
"""The hybrid encoder sized on dev (`benchmarks/rope_encoding_budget.py`): restart 0 from the amortised encoder and
one random restart, 400 Adam steps (`rope_plans.py --hybrid-restarts 2 --hybrid-steps 400`)."""
INFOGAN_LONG = "InfoGAN, hybrid 2 × 400"
DCGAN_LONG = "DCGAN, hybrid 2 × 400"
"""The plain GAN of the recipe (w = 32, a 24-d code, no MI or coverage term: it has no Q), with an amortised encoder
trained after it as the others' (session 40) and the same 2 × 400 hybrid."""
DCGAN_SEEDS = (0, 1, 2)
"""The recipe's DCGAN seeds trained and checked (seed 2 in session 41)."""
SHIPPED = "Causal InfoGAN, shipped (seed 2 at float16)"
"""The shipped rope model (assets/models/rope-cigan since session 41): LONG's seed 2 with its weight matrices stored at
float16, checked as shipped (its saved settings: the 2 × 400 hybrid, the haze floor 0.3)."""
TRELLIS = "Causal InfoGAN, 2 × 400, classifier trellis"
"""LONG's ends (`rope_plans.py --reuse-encodings`), decoded by the trellis judged by the causal classifier (16
candidates a step, σ 0.05 / 0.2, the ends too)."""
INFOGAN_TRELLIS = "InfoGAN, 2 × 400, classifier trellis"
CLEARED_TRELLIS = "Causal InfoGAN, 2 × 400, classifier trellis on cleared frames"
"""TRELLIS with the classifier scoring the candidates after the haze floor, as the check sees them
(`rope_plans.py --trellis-cleared`; session 40): TRELLIS's classifier scored G's frames as drawn, haze and all.
Causal InfoGAN's three seeds (InfoGAN's seed 2 only)."""
INFOGAN_CLEARED_TRELLIS = "InfoGAN, 2 × 400, classifier trellis on cleared frames"
GATE_TRELLIS = "Causal InfoGAN, 2 × 400, gate + classifier trellis (not imagined)"
"""LONG's ends, the trellis choosing frames first by the check's gate (`cigan.rope.gate_score`, on the frames after
the haze floor) and then by the classifier: the gate's fits start from training frames, so not the imagined
protocol — a measure of what a judge of single frames could buy (session 40, seed 0)."""
HTM = "Causal InfoGAN, 2 × 400, imagined graph (HTM)"
"""LONG's ends, planned through a graph of 3,000 frames G draws from the prior plus each task's generated ends,
edges the causal classifier's ≥ 0.5 among each frame's 8 nearest (`cigan.rope.hallucinated`, cleared by the haze
floor as the line's frames are; `rope_plans.py --hallucinated 3000`); the line stands in where no path exists
(session 42)."""
W32_SOURCES = {  # --recipe w32-code24-floor: w = 32, a 24-d code, decoded with the haze floor chosen on dev (0.3)
    # the plans' ends encoded as the preset's (hybrid: the amortised encoder + 4 × 50 search steps); seed 1's
    # encoder was trained after its GAN, by rope_train --resume
    **{("Causal InfoGAN", s): (f"rope_plans_tracked/w32code24_seed{s}_floor", "Causal InfoGAN") for s in W32_SEEDS},
    # the same G, the ends encoded by the paper's latent search (16 restarts × 200 steps; the preset DCGAN's
    # encoder): seeds 0 and 1 (seed 1's check ran before its encoder existed, so "hybrid" fell back to the search)
    **{(SEARCH, s): (f"rope_plans_tracked/w32code24_seed{s}_floor_search", "Causal InfoGAN") for s in SEARCH_SEEDS},
    **{(SEARCH_PAIR, s): (f"rope_plans_tracked/w32code24_seed{s}_floor", "Causal InfoGAN") for s in SEARCH_SEEDS},
    ("InfoGAN", 2): ("rope_plans_tracked/infogan_w32code24_seed2_floor", "InfoGAN"),
    # the same G, the ends encoded by the hybrid sized on dev (2 restarts × 400 steps): 8 s an image on one thread
    **{(LONG, s): (f"rope_plans_tracked/w32code24_seed{s}_floor_h2x400", "Causal InfoGAN") for s in W32_SEEDS},
    # the fair control: InfoGAN of the same recipe and encoder, three seeds (seeds 0 and 1 trained in session 39)
    **{(INFOGAN_LONG, s): (f"rope_plans_tracked/infogan_w32code24_seed{s}_floor_h2x400", "InfoGAN") for s in W32_SEEDS},
    # and the plain GAN of the same recipe and encoder (session 40)
    **{(DCGAN_LONG, s): (f"rope_plans_tracked/dcgan_w32code24_seed{s}_floor_h2x400", "DCGAN") for s in DCGAN_SEEDS},
    # the same ends (reused), the line's inner frames and its ends chosen by the causal classifier's trellis
    (TRELLIS, 2): ("rope_plans_tracked/w32code24_seed2_floor_h2x400_trellis_classifier",
                   "Causal InfoGAN, classifier trellis"),
    (INFOGAN_TRELLIS, 2): ("rope_plans_tracked/infogan_w32code24_seed2_floor_h2x400_trellis_classifier",
                           "InfoGAN, classifier trellis"),
    # seed 2 in session 40, seeds 0 and 1 in session 41
    **{(CLEARED_TRELLIS, s): (f"rope_plans_tracked/w32code24_seed{s}_floor_h2x400_trellis_classifier_cleared",
                              "Causal InfoGAN, classifier trellis") for s in W32_SEEDS},
    (INFOGAN_CLEARED_TRELLIS, 2): ("rope_plans_tracked/infogan_w32code24_seed2_floor_h2x400_trellis_classifier_cleared",
                                   "InfoGAN, classifier trellis"),
    (GATE_TRELLIS, 0): ("rope_plans_tracked/w32code24_seed0_floor_h2x400_trellis_gate",
                        "Causal InfoGAN, gate + classifier trellis"),
    (SHIPPED, 2): ("rope_plans_tracked/shipped_w32code24_seed2_float16", "Causal InfoGAN"),
    **{(HTM, s): (f"rope_plans_tracked/w32code24_seed{s}_floor_h2x400_htm", "Causal InfoGAN, imagined graph")
       for s in W32_SEEDS},
    # the preset's models on the same tasks, so that the recipe is read against them, and the same controls
    **{(f"{label}, preset", s): src for (label, s), src in TRACKED_SOURCES.items()
       if label in ("Causal InfoGAN", "DCGAN")},
    **{k: src for k, src in TRACKED_SOURCES.items() if k[0] not in MODELS},
}
PAIRS = (("Causal InfoGAN", "DCGAN"), ("Causal InfoGAN", "InfoGAN"), ("Causal InfoGAN", "Causal InfoGAN, preset"),
         ("Causal InfoGAN", "DCGAN, preset"), (SEARCH, SEARCH_PAIR), (SEARCH, "DCGAN, preset"),
         (SEARCH, "InfoGAN"), (SEARCH, "replay graph (no learning)"), (LONG, "Causal InfoGAN"), (LONG, "DCGAN, preset"),
         (LONG, INFOGAN_LONG), (LONG, DCGAN_LONG), (INFOGAN_LONG, DCGAN_LONG), (LONG, "replay graph (no learning)"),
         (TRELLIS, LONG), (INFOGAN_TRELLIS, INFOGAN_LONG), (TRELLIS, INFOGAN_TRELLIS), (GATE_TRELLIS, LONG),
         (CLEARED_TRELLIS, LONG), (INFOGAN_CLEARED_TRELLIS, INFOGAN_LONG), (CLEARED_TRELLIS, TRELLIS),
         (SHIPPED, LONG), (HTM, LONG))
SAME_G = {(TRELLIS, LONG), (INFOGAN_TRELLIS, INFOGAN_LONG), (GATE_TRELLIS, LONG), (CLEARED_TRELLIS, LONG),
          (INFOGAN_CLEARED_TRELLIS, INFOGAN_LONG), (SHIPPED, LONG), (CLEARED_TRELLIS, TRELLIS), (HTM, LONG)}
"""Pairs that plan with the same generators, one seed against three: their difference is taken over the seeds both
rows have (seed-matched), not between the means of all of each row's seeds."""
ANY_SEED = {"w32-code24-floor": {"Causal InfoGAN, 2 × 400, any seed": (LONG,),
                                 "InfoGAN, 2 × 400, any seed": (INFOGAN_LONG,),
                                 "DCGAN, 2 × 400, any seed": (DCGAN_LONG,),
                                 "Causal InfoGAN or InfoGAN, 2 × 400, any seed": (LONG, INFOGAN_LONG),
                                 "any of the three models, 2 × 400, any seed": (LONG, INFOGAN_LONG, DCGAN_LONG)}}
"""Per recipe, rows whose task passes when any seed of any of their labels passes it: an oracle's choice, per
task, among the plans of the generators trained — the ceiling of picking among them by a perfect judge (no
planner has one), not a method."""


@dataclass
class Args:
    results: Path = RESULTS
    """Folder the SOURCES' paths are relative to."""
    resamples: int = 10_000
    seed: int = 0
    out: Path | None = None
    """Also write the table here (markdown)."""
    figure: Path | None = None
    """Also draw the FIGURE_ROWS of the recipe here (PNG): each row's mean with its interval and every seed."""
    judge: Literal["chamfer", "tracked"] = "chamfer"
    """Whose verdicts: the chamfer check's (SOURCES) or the tracked check's (TRACKED_SOURCES)."""
    step_test: Path = RESULTS / "rope_subpixel_gate/dev/step_test.json"
    """--judge tracked: the thresholds (one poke, replay residual, gate) at which the controls' saved fits pass."""
    recipe: Literal["preset", "w32-code24-floor"] = "preset"
    """--judge tracked: the models' recipe: the preset's three models, three seeds each (TRACKED_SOURCES), or
    w = 32 with a 24-d code and the haze floor 0.3 (W32_SOURCES: Causal InfoGAN's seeds 0, 1, 2 with the 4 × 50 and
    the 2 × 400 hybrid encoders and seeds 0, 1 with the latent search, InfoGAN's seed 2 with the 4 × 50 and seeds
    0, 1, 2 with the 2 × 400, DCGAN's seeds 0, 1, 2 with the 2 × 400, the shipped float16 copy of Causal
    InfoGAN's seed 2, both InfoGANs' seed 2 decoded by the
    classifier trellis on the 2 × 400 ends, on G's frames and on the cleared ones, Causal InfoGAN's seeds 0 and 1 by
    the cleared one too, and Causal InfoGAN's seed 0 by the gate trellis), beside the preset's Causal InfoGAN and DCGAN; with the tasks some seed passes (ANY_SEED)."""


def _read(path: Path, label: str, cache: dict) -> dict:
    """A results.json, read once (`cache`: several rows come from one run's file)."""
    if path not in cache:
        if not path.is_file():
            raise CiganError(f"{path}: not found (run benchmarks/rope_plans.py for {label} first)")
        cache[path] = json.loads(path.read_text())
    return cache[path]


def _verdicts(r: dict, method: str, path: Path, step_test: dict | None) -> np.ndarray:
    """(n,) the per-task verdicts of `method` in a results.json: a rope_plans.py run's `per_task`, or (a
    rope_subpixel.py run, `step_test` given) the tracked fits' saved steps, replays and gates at its thresholds."""
    if method in r.get("per_task", {}) and "feasible" in r["per_task"][method]:
        return np.asarray(r["per_task"][method]["feasible"], bool)
    if step_test is not None and "tracked" in r.get(method, {}):
        return stored_passes(r[method]["tracked"], r[method]["gate_ok"], step_test["one_poke"],
                             step_test["replay_residual"], step_test["gate"])
    raise CiganError(f"{path}: no per-task exact-check verdicts for {method!r}")


def _sources(args: Args) -> dict:
    return (SOURCES if args.judge == "chamfer" else  # looked up here, so that a test can swap them
            {"preset": TRACKED_SOURCES, "w32-code24-floor": W32_SOURCES}[args.recipe])


def label_seeds(args: Args) -> dict[str, list[int]]:
    """Per label, the seed of each of load()'s flags, in their order."""
    seeds = {}
    for label, s in _sources(args):
        seeds.setdefault(label, []).append(s)
    return seeds


def load(args: Args) -> tuple[np.ndarray, dict[str, list[np.ndarray]], dict[str, list[float | None]]]:
    """(the tasks' runs (n,), per label the feasible flags (n,) of each seed, per label each seed's median
    trajectory score or None)."""
    if args.judge == "chamfer" and args.recipe != "preset":
        raise CiganError(f"--recipe {args.recipe} is read by the tracked check only: add --judge tracked")
    sources = _sources(args)
    step_test = None
    if args.judge == "tracked":
        if not args.step_test.is_file():
            raise CiganError(f"{args.step_test}: not found (the dev run of benchmarks/rope_subpixel.py writes it)")
        step_test = json.loads(args.step_test.read_text())
        missing = {"one_poke", "replay_residual", "gate"} - set(step_test)
        if missing:
            raise CiganError(f"{args.step_test}: no {', '.join(sorted(missing))} (not a step-test file)")
    tasks, flags, scores, read = None, {}, {}, {}
    for (label, _), (folder, method, *score_folder) in sources.items():
        path = args.results / folder / "results.json"
        r = _read(path, label, read)
        verdicts = _verdicts(r, method, path, step_test)
        t = np.asarray(r["tasks"])
        held = r.get("held_out_runs")
        if held is not None and not np.isin(t[:, 0] // FRAMES_PER_RUN, held).all():
            raise CiganError(f"{path}: its tasks' runs (start frame // {FRAMES_PER_RUN}) are not its held-out runs: "
                             f"its data does not have {FRAMES_PER_RUN} frames a run")
        if tasks is None:
            tasks = t
        elif not np.array_equal(t, tasks):
            raise CiganError(f"{path}: its tasks differ from the other results' (the intervals pair the same tasks)")
        flags.setdefault(label, []).append(verdicts)
        rs = _read(args.results / score_folder[0] / "results.json", label, read) if score_folder else r
        ts = rs.get("per_task", {}).get(method, {}).get("trajectory_score")
        if ts is not None and score_folder and not np.array_equal(np.asarray(rs["tasks"]), tasks):
            raise CiganError(f"{args.results / score_folder[0]}/results.json: its tasks differ from {path}'s")
        scores.setdefault(label, []).append(None if ts is None else float(np.median(ts)))
    return tasks[:, 0] // FRAMES_PER_RUN, flags, scores


def bootstrap(runs: np.ndarray, flags: dict[str, list[np.ndarray]], n: int, seed: int,
              seeds: dict[str, list[int]] | None = None) -> dict:
    """Per label: the mean over seeds of the pass rate and its 95% interval over resampled runs; per pair of
    PAIRS the difference of the means and its interval, with the same resampled runs. `seeds`: per label, the seed
    of each of its flags; a pair of SAME_G then differs over the seeds both labels have."""
    ids, inv = np.unique(runs, return_inverse=True)
    R = len(ids)
    rng = np.random.default_rng(seed)
    counts = np.stack([np.bincount(rng.integers(0, R, R), minlength=R) for _ in range(n)])  # (n, R) run weights
    w = counts[:, inv].astype(np.float64)  # (n, tasks): each task weighted by its run's draws
    means = {}
    out = {"n_tasks": int(len(runs)), "n_runs": int(R), "tasks_per_run_max": int(np.bincount(inv).max()),
           "resamples": n, "rows": {}, "differences": {}}
    per_seed = {}  # label → (n, S) resampled rates of each seed
    for label, fs in flags.items():
        f = np.stack(fs).astype(np.float64)  # (S, tasks)
        per_seed[label] = w @ f.T / w.sum(1, keepdims=True)
        boot = per_seed[label].mean(1)  # (n,) mean over seeds of the resampled rates
        means[label] = boot
        out["rows"][label] = {"seeds": len(fs), "per_seed": f.mean(1).tolist(), "mean": float(f.mean()),
                              "low": float(np.percentile(boot, 2.5)), "high": float(np.percentile(boot, 97.5))}
    for a, b in PAIRS:
        if a not in means or b not in means:
            continue
        name, d, passes = f"{a} − {b}", means[a] - means[b], {}
        point = out["rows"][a]["mean"] - out["rows"][b]["mean"]
        if (a, b) in SAME_G and seeds is not None:
            common = sorted(set(seeds[a]) & set(seeds[b]))
            if not common:
                continue
            ia, ib = ([seeds[x].index(c) for c in common] for x in (a, b))
            d = per_seed[a][:, ia].mean(1) - per_seed[b][:, ib].mean(1)
            point = float(np.mean([out["rows"][a]["per_seed"][i] for i in ia])
                          - np.mean([out["rows"][b]["per_seed"][i] for i in ib]))
            name += f" (seed{'s' if len(common) > 1 else ''} {', '.join(map(str, common))}, the same G)"
            fa, fb = (np.stack([flags[x][i] for i in idx]) for x, idx in ((a, ia), (b, ib)))
            # the same G's plans task by task (summed over the common seeds): how many verdicts the change flips
            passes = {"passes": {"both": int((fa & fb).sum()), "only_first": int((fa & ~fb).sum()),
                                 "only_second": int((~fa & fb).sum())}}
        out["differences"][name] = {"mean": point, "low": float(np.percentile(d, 2.5)),
                                    "high": float(np.percentile(d, 97.5)),
                                    **passes}
    return out


JUDGES = {"chamfer": "exact check (chamfer fits)",
          "tracked": "tracked check (`cigan.rope.tracked_check`: sub-pixel tracked fits, the gate on either fit, "
                     "each moving step replayed through the simulator)"}


def table(r: dict, command: str, scores: dict[str, list[float | None]], judge: str = "chamfer") -> str:
    pc = lambda x: f"{100 * x:.1f}%"
    sc = lambda xs: " / ".join("–" if x is None else f"{x:.3g}" for x in xs)
    lines = [f"# Rope benchmark: pass rates with intervals over runs", "",
             f"`{command}` — judge: the {JUDGES[judge]}. {r['n_tasks']} tasks from {r['n_runs']} runs (at most "
             f"{r['tasks_per_run_max']} a run); 95% percentile bootstrap over the runs, {r['resamples']:,} resamples; "
             f"a model's seeds share the tasks, so they are resampled together.", "",
             "| method | seeds | feasible, per seed | mean | 95% interval (runs resampled) | trajectory score "
             "(median), per seed |",
             "|---|---|---|---|---|---|"]
    for label, row in r["rows"].items():
        lines.append(f"| {label} | {row['seeds']} | {' / '.join(pc(x) for x in row['per_seed'])} | {pc(row['mean'])} | "
                     f"{pc(row['low'])} – {pc(row['high'])} | {sc(scores.get(label, []))} |")
    lines += ["", "| difference of the means | value | 95% interval | same G: tasks passed by both / the first "
              "only / the second only |", "|---|---|---|---|"]
    for k, d in r["differences"].items():
        both = " / ".join(str(d["passes"][x]) for x in ("both", "only_first", "only_second")) if "passes" in d else ""
        lines.append(f"| {k} | {100 * d['mean']:+.1f} pts | {100 * d['low']:+.1f} – {100 * d['high']:+.1f} pts | "
                     f"{both} |")
    return "\n".join(lines) + "\n"


def infeasible_shuffles(args: Args, flags: dict[str, list[np.ndarray]]) -> dict | None:
    """--judge tracked: the shuffled control among the shuffles that are infeasible on their TRUE states (the test
    run's `truth_feasible`, written by `rope_subpixel.py --truth-only`). A shuffle can be a feasible path — two
    neighbouring frames swapped make steps that one poke can make — and a judge that passes it is right to; the
    control's question is how many infeasible orders the judge lets through. None: no truth stored."""
    if args.judge != "tracked":
        return None
    path = args.results / CONTROLS_TRACKED / "results.json"
    truth = json.loads(path.read_text()).get("truth_feasible", {}).get("shuffled")
    if truth is None:
        return None
    feasible = np.asarray(truth["feasible"], bool)
    passed = flags["shuffled (control)"][0]
    if feasible.shape != passed.shape:
        raise CiganError(f"{path}: truth_feasible holds {feasible.size} shuffled plans, the verdicts {passed.size}")
    bad = ~feasible
    return {"infeasible": int(bad.sum()), "passed": int((passed & bad).sum()),
            "rate": float((passed & bad).sum() / max(bad.sum(), 1)),
            "false_passes": np.flatnonzero(passed & bad).tolist(),
            "true_passes": np.flatnonzero(passed & feasible).tolist(), "feasible": np.flatnonzero(feasible).tolist()}


def graph_paths(args: Args, flags: dict[str, list[np.ndarray]]) -> list[dict]:
    """Per seed of HTM's rows (when the recipe has them): the tasks its imagined graph found a path for (the
    others plan by the line), and how many of those the graph's plan and the line pass — the graph's own effect,
    apart from the tasks where the line stands in."""
    out, seeds = [], label_seeds(args)
    for (label, seed), (folder, method, *_) in _sources(args).items():
        if label != HTM or LONG not in flags:
            continue
        info = _read(args.results / folder / "results.json", label, {}).get("hallucinated", {}).get(method)
        if info is None:
            raise CiganError(f"{args.results / folder}: no imagined-graph record for {method!r}")
        found = np.asarray(info["found"], bool)
        graph, line = flags[HTM][seeds[HTM].index(seed)], flags[LONG][seeds[LONG].index(seed)]
        out.append({"seed": seed, "found": int(found.sum()), "graph_passes": int((graph & found).sum()),
                    "line_passes": int((line & found).sum()), "edges": info.get("edges"),
                    "elsewhere": [int((graph & ~found).sum()), int((line & ~found).sum())]})
    return out


def any_seed(flags: dict[str, list[np.ndarray]], groups: dict[str, tuple[str, ...]]) -> dict[str, list[np.ndarray]]:
    """Per group of ANY_SEED whose labels are all in `flags`: one row of flags, a task passing when any seed of any
    of the group's labels passes it."""
    return {name: [np.any([f for label in labels for f in flags[label]], axis=0)]
            for name, labels in groups.items() if all(label in flags for label in labels)}


FIGURE_ROWS = {"w32-code24-floor": {
    "real path (control)": "real path (control)",
    "replay graph (no learning)": "replay graph over training frames (no learning)",
    LONG: "Causal InfoGAN, w32 / code 24, 2 × 400 encoding",
    SHIPPED: "Causal InfoGAN, shipped (seed 2 of the above, float16)",
    INFOGAN_LONG: "InfoGAN, w32 / code 24, 2 × 400 encoding",
    DCGAN_LONG: "DCGAN, w32 / code 24, 2 × 400 encoding",
    "Causal InfoGAN": "Causal InfoGAN, w32 / code 24, 4 × 50 encoding",
    "Causal InfoGAN, preset": "Causal InfoGAN, preset (w16 / code 7)",
    "DCGAN, preset": "DCGAN, preset (w16 / code 7)",
    "shuffled (control)": "real frames shuffled (control)",
    "crossfade (control)": "crossfade (control)"}}
"""Per recipe, the rows --figure draws, top to bottom, with their names on the figure (a recipe not listed: every
row, by its label)."""
FLOOR = 0.5
"""Issue 14's floor for Causal InfoGAN's imagined plans (mean over 3 seeds), drawn on the figure."""


def figure(r: dict, names: dict[str, str], path: Path, title: str) -> None:
    """Horizontal bars of the rows' mean pass rates with their 95% intervals over resampled runs, each seed a dot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [k for k in names if k in r["rows"]]
    rows = [r["rows"][k] for k in labels]
    y = np.arange(len(rows))[::-1]
    fig, ax = plt.subplots(figsize=(9, 0.42 * len(rows) + 1.5))
    means = np.array([row["mean"] for row in rows]) * 100
    err = np.array([[row["mean"] - row["low"], row["high"] - row["mean"]] for row in rows]).T * 100
    ax.barh(y, means, xerr=err, color="#9ecae1", edgecolor="#3182bd", capsize=3, error_kw={"lw": 1})
    for yi, row in zip(y, rows):
        ax.plot(np.array(row["per_seed"]) * 100, np.full(len(row["per_seed"]), yi), "o", ms=4, color="#08306b")
    seeds = lambda k: "" if r["rows"][k]["seeds"] == 1 else f" ({r['rows'][k]['seeds']} seeds)"
    ax.set_yticks(y, [names[k] + seeds(k) for k in labels], fontsize=8)
    ax.axvline(100 * FLOOR, color="#d62728", ls="--", lw=1)
    ax.text(100 * FLOOR + 1, y[-1] - 0.6, "issue 14's floor", color="#d62728", fontsize=7, va="top")
    ax.set_xlim(0, 100)
    ax.set_xlabel(f"plans that pass the check, % of the {r['n_tasks']} tasks\n(bar: mean over seeds; line: 95% "
                  "interval, runs resampled; dots: each seed)", fontsize=8)
    ax.set_title(title, fontsize=9)
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    write_atomic(path, buf.getvalue())


def main(args: Args) -> dict:
    runs, flags, scores = load(args)
    r = bootstrap(runs, flags, args.resamples, args.seed, label_seeds(args))
    r["trajectory_score_median"] = scores
    text = table(r, "python benchmarks/rope_intervals.py" + "".join(f" {a}" for a in sys.argv[1:]), scores, args.judge)
    oracle = any_seed(flags, ANY_SEED.get(args.recipe, {}) if args.judge == "tracked" else {})
    if oracle:  # the same resamples of the runs (same seed), so its intervals read beside the table's
        r["any_seed"] = bootstrap(runs, oracle, args.resamples, args.seed)["rows"]
        text += ("\nTasks that some seed passes — an oracle's pick per task among the trained generators' plans, "
                 "the ceiling of choosing among them by a perfect judge, not a method:\n\n"
                 "| tasks passed by any seed of | tasks | share | 95% interval (runs resampled) |\n|---|---|---|---|\n"
                 + "".join(f"| {name} | {int(round(row['mean'] * len(runs)))} of {len(runs)} | "
                           f"{100 * row['mean']:.1f}% | {100 * row['low']:.1f}% – {100 * row['high']:.1f}% |\n"
                           for name, row in r["any_seed"].items()))
    if (sh := infeasible_shuffles(args, flags)) is not None:
        r["infeasible_shuffles"] = sh
        text += (f"\nShuffled plans infeasible on their true states: {sh['infeasible']} of {len(runs)}; the judge "
                 f"passes {sh['passed']} of them ({100 * sh['rate']:.1f}%: plans {sh['false_passes']}). Feasible "
                 f"on their true states: plans {sh['feasible']} (passed: {sh['true_passes']}).\n")
    if paths := graph_paths(args, flags):
        r["graph_paths"] = paths
        text += ("\nThe imagined graph (HTM) on the tasks it found a path for (elsewhere the line stands in):\n\n"
                 "| seed | edges | tasks with a path | the graph's plan passes | the line passes (same tasks) | "
                 "elsewhere: graph row / line |\n|---|---|---|---|---|---|\n"
                 + "".join(f"| {p['seed']} | {p['edges']} | {p['found']} of {len(runs)} | {p['graph_passes']} | "
                           f"{p['line_passes']} | {p['elsewhere'][0]} / {p['elsewhere'][1]} |\n" for p in paths))
    print(text)
    if args.out is not None:
        write_atomic(args.out, text.encode())
    if args.figure is not None:
        names = FIGURE_ROWS.get(args.recipe if args.judge == "tracked" else "", {k: k for k in r["rows"]})
        figure(r, names, args.figure,
               f"Rope, {args.judge} check, recipe {args.recipe}: imagined plans and the controls")
    return r


if __name__ == "__main__":
    try:
        main(tyro.cli(Args))
    except CiganError as e:
        raise SystemExit(f"error: {e}")
