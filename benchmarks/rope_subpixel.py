"""Does a sub-pixel fit let the exact check tell real paths from shuffled ones? Tuned on dev, reported on test.

    python benchmarks/rope_subpixel.py --data runs/rope-data --split dev --out benchmarks/results/rope_subpixel/dev
    python benchmarks/rope_subpixel.py --data runs/rope-data --split test --out benchmarks/results/rope_subpixel/test

dev: `benchmarks/rope_check_dev.py`'s tasks and reference (training runs just before the calibration runs; the
other training runs as reference). test: the 57 tasks of `benchmarks/rope_plans.py` (held-out runs; every training
run as reference). The real and the shuffled plans of each task are checked as the check does
(`check.check_plans`: tracked chamfer fits, the gate); then each plan's states are recovered again by each of
`--fits`: "chamfer" (the check's own), "refined" (each chamfer state refined against the frame's brightness,
`cigan.rope.subpixel.refine`; profile from 2,000 reference frames with their true states) and "tracked"
(`subpixel.track`: the best by brightness of the refined chamfer fit and of refined one-poke moves of the previous
frame's state, from the true start). Measured:

1. the fits' accuracy: the Hausdorff distance (`curve_distance`) of each recovered state to the frame's true state,
   and of the chamfer and refined fits started from the true state (each fit's own bias);
2. the step test on each fit's states: the largest step and end errors, and the poke replay of every moving step
   (`cigan.rope.poke_replay`) of the plans that pass the gate and the largest one-poke threshold swept;
3. the trade-off: real and shuffled plans passed at each (one-poke, replay residual) pair, per fit.

Writes `--out`/results.json and tradeoff.png (real against shuffled plans passed, per fit).
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import tyro

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rope_check_dev import dev_split, hit_spans, plan_record, shown_frames  # noqa: E402
from rope_samples import calibration  # noqa: E402

from cigan.io import jsonable, write_json  # noqa: E402
from cigan.rope import check, dataset, subpixel, tracked_check  # noqa: E402
from cigan.rope.poke_replay import poke_residual  # noqa: E402
from cigan.rope.simulator import RopeParams, curve_distance  # noqa: E402

FITS = ("chamfer", "refined", "tracked")
CONTROLS = ("real path", "shuffled", "crossfade", "stay then jump")
GATES = ("chamfer", "either")
"""Which fit the gate judges a frame by: "chamfer", the check's own fit (as `check.check_plans`); "either", the
frame is one rope when the chamfer fit or the step test's own fit passes the gate (a frame is one rope if some one
rope explains it; the thresholds as calibrated on chamfer fits of real frames)."""


@dataclass
class Args:
    data: Path = Path("runs/rope-data")
    """The saved RopeData folder (`cigan data rope --runs 300 --seed 0`, the shipped model's data)."""
    n_tasks: int = 57
    n_frames: int = 10
    calibration: Path = Path("runs/rope-calibration.json")
    """rope_samples.py's cache of the check's calibration (the thresholds rope_plans.py uses)."""
    calib_pairs: int = 200
    calib_share: float = 0.2
    seed: int = 0
    threads: int = 2
    profile_frames: int = 2000
    """Reference frames (with true states) the brightness profile is measured on."""
    pokes: tuple[float, ...] = tuple(np.round(np.arange(0.10, 0.1801, 0.01), 3))
    """One-poke thresholds swept."""
    residuals: tuple[float, ...] = (0.01, 0.015, 0.02, 0.025, 0.03, 0.04, 0.05, 0.06, 1.0)
    """Poke-replay residuals swept (1.0: no replay)."""
    replay: bool = True
    controls: tuple[str, ...] = CONTROLS
    """Which plans to check: real paths and shuffled ones (the trade-off's two sides) and the frame controls
    (crossfade, stay then jump: `check.crossfade`, `check.stay_then_jump` between the task's real end frames)."""
    split: str = "dev"
    """dev (tune here) or test (the 57 tasks the README reports)."""
    fits: tuple[str, ...] = ("chamfer", "refined", "tracked")
    """Which recoveries to run the step test on (each replay of the real paths takes minutes)."""
    out: Path = Path("benchmarks/results/rope_subpixel/dev")
    dev_results: Path | None = None
    """With --split test: the dev run's results.json, whose choice of thresholds (`choose`) the test is read at."""
    truth_only: bool = False
    """Only add to `--out`/results.json (then rewrite the table) which real and shuffled plans are feasible on
    their TRUE states under dev's choice (`truth_feasible`): what a perfect fit would pass."""
    table_only: bool = False
    """Only rewrite `--out`/table.md (and tradeoff.png) from `--out`/results.json."""


def step_numbers(states: np.ndarray, starts: np.ndarray, goals: np.ndarray) -> dict[str, np.ndarray]:
    """Per plan (n, T, L, 2): its steps (n, T-1), and its first frame's distance to the start and last to the goal."""
    return {"steps": curve_distance(states[:, 1:], states[:, :-1]),
            "start_error": curve_distance(states[:, 0], starts), "goal_error": curve_distance(states[:, -1], goals)}


def gate_ok(records: list[dict], cal: check.Calibration) -> np.ndarray:
    """(n,) the plans whose every frame is one rope (`check.gate_passes` on each plan's worst frame numbers)."""
    worst = {k: np.asarray([r[k] for r in records]) for k in ("max_residual", "max_unexplained", "min_area")}
    return check.gate_passes(worst["max_residual"], worst["max_unexplained"], worst["min_area"], cal)


def frame_gate(frames: np.ndarray, states: np.ndarray, cal: check.Calibration) -> np.ndarray:
    """(n, T) whether each frame (n, T, 64, 64) passes the gate against the render of its state (n, T, L, 2)."""
    return tracked_check.frame_numbers(frames, states, cal)[3]


def worst_step(num: dict) -> np.ndarray:
    """(n,) each plan's largest step or end error (`step_numbers`): what the one-poke threshold bounds."""
    return np.maximum(num["steps"].max(1), np.maximum(num["start_error"], num["goal_error"]))


def replay_residuals(states: np.ndarray, steps: np.ndarray, live: np.ndarray, stay: float, params: RopeParams,
                     seed: int) -> np.ndarray:
    """(n, T-1) poke-replay residual of each moving step (≥ stay) of the plans `live`; 0 elsewhere."""
    out = np.zeros_like(steps)
    mask = np.zeros_like(steps, bool)
    mask[live] = steps[live] >= stay
    if mask.any():
        out[mask] = poke_residual(states[:, :-1][mask], states[:, 1:][mask], params, seed=seed)[0]
    return out


def passes(num: dict, ok: np.ndarray, res: np.ndarray, one_poke: float, residual: float) -> np.ndarray:
    """(n,) the plans that pass at (one poke, residual): the gate (`ok`), both ends and every step ≤ one poke,
    every replayed step ≤ residual."""
    return ok & (worst_step(num) <= one_poke) & (res.max(1) <= residual)


def stored_passes(fit_result: dict, gate_ok_chamfer, one_poke: float, residual: float, gate: str) -> np.ndarray:
    """`passes` on a saved results.json's control (`r[control][fit]`, its chamfer-gate verdicts
    `r[control]["gate_ok"]`) under `gate` ("chamfer" or "either"): per-plan verdicts without refitting."""
    num = {k: np.asarray(fit_result[k], np.float64) for k in ("steps", "start_error", "goal_error")}
    ok = np.asarray(fit_result["gate_ok_either"] if gate == "either" else gate_ok_chamfer, bool)
    return passes(num, ok, np.asarray(fit_result["replay"], np.float64), one_poke, residual)


def tradeoff(num: dict, ok: np.ndarray, res: np.ndarray, pokes, residuals) -> list[list[float]]:
    """Share of plans passing (`passes`) at each (one poke, residual)."""
    return [[float(passes(num, ok, res, p, q).mean()) for q in residuals] for p in pokes]


def tradeoff_key(gate: str) -> str:
    """Where a fit's trade-off under `gate` is stored (runs before the "either" gate have only "tradeoff")."""
    return "tradeoff" if gate == "chamfer" else f"tradeoff_{gate}_gate"


def choose(r: dict, fit: str, shuffled_max: float = 0.02, gate: str = "chamfer") -> dict | None:
    """The (one poke, residual) pair of a run's trade-off that passes the most real paths while passing at most
    `shuffled_max` of the shuffled ones (ties: the largest thresholds, the least strict); None when none does."""
    key = tradeoff_key(gate)
    if key not in r["real path"].get(fit, {}):
        return None
    real, shuf = np.asarray(r["real path"][fit][key]), np.asarray(r["shuffled"][fit][key])
    ok = shuf <= shuffled_max + 1e-12
    if not ok.any():
        return None
    score = np.where(ok, real, -1.0)
    k, j = max(zip(*np.nonzero(score == score.max())))
    return {"fit": fit, "gate": gate, "one_poke": r["pokes"][k], "residual": r["residuals"][j],
            "real": float(real[k, j]), "shuffled": float(shuf[k, j])}


def _gates(r: dict, fit: str) -> list[str]:
    return [g for g in GATES if tradeoff_key(g) in r["real path"].get(fit, {})]


def _frame_controls(r: dict) -> list[str]:
    return [c for c in ("crossfade", "stay then jump") if c in r]


def table(r: dict, dev: dict | None) -> str:
    """The run as markdown: fit errors per control, each fit's trade-off under each gate, the frame controls' pass
    rates, and (test) the numbers at dev's choice."""
    lines = [f"# Sub-pixel fits and the step test, {r['split']} tasks ({len(r['tasks'])} tasks, runs "
             f"{r['runs'][0]}-{r['runs'][-1]})", "", f"`{r['command']}`", "",
             "Fit error: Hausdorff distance (table units; 1 px = 0.0156) of each recovered state to its frame's true "
             "state, over every frame of the real and the shuffled plans.", "",
             "| control | fit | median | p90 | p99 |", "|---|---|---|---|---|"]
    for name in ("real path", "shuffled"):
        for fit, e in r[name]["fit_error"].items():
            lines.append(f"| {name} | {fit} | {e['median']:.4f} | {e['p90']:.4f} | {e['p99']:.4f} |")
    frame_controls = _frame_controls(r)
    if frame_controls:
        lines += ["", "Frames passing the gate (plans whose every frame is one rope), per control and fit:", "",
                  "| control | " + " | ".join(f"{f}: chamfer gate / either gate" for f in r["fits"]) + " |",
                  "|---|" + "---|" * len(r["fits"])]
        for name in ("real path", "shuffled", *frame_controls):
            cells = [f"{100 * np.mean(r[name]['gate_ok']):.1f}% / {100 * np.mean(r[name][f]['gate_ok_either']):.1f}%"
                     for f in r["fits"]]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    for fit in r["fits"]:
        for gate in _gates(r, fit):
            key = tradeoff_key(gate)
            lines += ["", f"**{fit}, {gate} gate**: real paths / shuffled plans passed (%), the gate and every step "
                      "and end ≤ one poke (rows), every replayed step ≤ the residual (columns; 1 = no replay)", "",
                      "| one poke | " + " | ".join(f"{q:g}" for q in r["residuals"]) + " |",
                      "|---|" + "---|" * len(r["residuals"])]
            real, shuf = np.asarray(r["real path"][fit][key]), np.asarray(r["shuffled"][fit][key])
            for k, p in enumerate(r["pokes"]):
                lines.append(f"| {p:.3f} | " + " | ".join(f"{100 * real[k, j]:.0f} / {100 * shuf[k, j]:.0f}"
                                                        for j in range(len(r["residuals"]))) + " |")
            c = choose(r, fit, gate=gate)
            lines += ["", f"Best with shuffled ≤ 2% here: " + ("none" if c is None else
                      f"one poke {c['one_poke']:g}, residual {c['residual']:g}: real {100 * c['real']:.1f}%, "
                      f"shuffled {100 * c['shuffled']:.1f}%")]
            for name in frame_controls:
                t = np.asarray(r[name][fit][key])
                at = "" if c is None else (f"{100 * t[r['pokes'].index(c['one_poke']), r['residuals'].index(c['residual'])]:.1f}%"
                                           " there, ")
                lines.append(f"{name}: {at}at most {100 * t.max():.1f}% anywhere in the sweep.")
    if dev is not None:
        heads = ["real", "shuffled", *frame_controls]
        lines += ["", "## At the thresholds chosen on dev", "",
                  f"| fit | gate | one poke | residual | dev {' / '.join(heads)} | {r['split']} {' / '.join(heads)} |",
                  "|---|---|---|---|---|---|"]
        for fit in r["fits"]:
            for gate in _gates(r, fit):
                c = choose(dev, fit, gate=gate) if fit in dev.get("fits", []) else None
                if c is None:
                    continue
                k, j = r["pokes"].index(c["one_poke"]), r["residuals"].index(c["residual"])
                key = tradeoff_key(gate)

                def at(run, name, k=k, j=j, key=key):
                    if name not in run or key not in run[name].get(fit, {}):
                        return "–"
                    return f"{100 * run[name][fit][key][k][j]:.1f}%"

                names = ("real path", "shuffled", *frame_controls)
                lines.append(f"| {fit} | {gate} | {c['one_poke']:g} | {c['residual']:g} | "
                             f"{' / '.join(at(dev, n) for n in names)} | {' / '.join(at(r, n) for n in names)} |")
    if "truth_feasible" in r:
        tf = r["truth_feasible"]
        lines += ["", f"On their true states, at one poke {tf['one_poke']:g} and residual {tf['residual']:g} (what a "
                  "perfect fit would pass):"]
        for name in ("real path", "shuffled"):
            ok = np.asarray(tf[name]["feasible"])
            row = r[name].get("tracked", {})
            passed = ""
            if tradeoff_key("either") in row:
                num = {k: np.asarray(row[k]) for k in ("steps", "start_error", "goal_error")}
                mine = (np.asarray(row["gate_ok_either"]) & (worst_step(num) <= tf["one_poke"])
                        & (np.asarray(row["replay"]).max(1) <= tf["residual"]))
                passed = (f"; the tracked check (either gate) passes {int(mine.sum())}, of which {int((mine & ok).sum())} "
                          f"are among them (plans {np.flatnonzero(mine).tolist()})")
            lines.append(f"- {name}: {int(ok.sum())} of {len(ok)} feasible (plans {np.flatnonzero(ok).tolist()}){passed}.")
    return "\n".join(lines) + "\n"


def true_step_test(true: np.ndarray, one_poke: float, residual: float, stay: float, params: RopeParams,
                   seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Per plan of TRUE states (n, T, L, 2): whether it passes the step test (every step ≤ one_poke, every moving
    step's replay ≤ residual), and its largest replay residual (0 where it failed on the step sizes alone)."""
    steps = curve_distance(true[:, 1:], true[:, :-1])
    small = steps.max(1) <= one_poke
    res = replay_residuals(true, steps, np.flatnonzero(small), stay, params, seed)  # the others fail on size
    return small & (res.max(1) <= residual), res.max(1)


def truth_feasible(args: Args, r: dict) -> dict:
    """Per real / shuffled plan, whether its frames' TRUE states pass the step test at the tracked check's thresholds
    (the dev run's choice, `step_test_choice`; this run's own for a dev run): every step ≤ one poke and every moving
    step's replay ≤ the residual. A shuffled plan can be feasible — a shuffle that swaps two neighbouring frames
    makes steps of one and two hits, and two small pokes are often one poke's result — so this, not 0, is what a
    judge with a perfect fit would pass."""
    dev = json.loads(args.dev_results.read_text()) if args.dev_results is not None else r
    c = step_test_choice(dev)
    if c is None:
        raise SystemExit("rope_subpixel --truth-only: the dev run has no choice (no pair meets the shuffled ceiling)")
    data = dataset.load(args.data)
    nodes = data.nodes.astype(np.float64)
    params = tracked_check.data_params(data)
    shown = shown_frames(data, np.asarray(r["tasks"]), args.n_frames, args.seed)
    out = {"one_poke": c["one_poke"], "residual": c["residual"]}
    for name in ("real path", "shuffled"):
        ok, worst = true_step_test(nodes[shown[name]], c["one_poke"], c["residual"], r["calibration"]["stay"],
                                   params, args.seed)
        out[name] = {"feasible": ok.tolist(), "max_true_replay": worst.tolist()}
        print(f"  {name}: {int(ok.sum())} of {len(ok)} plans feasible on their true states", flush=True)
    return out


def step_test_choice(r: dict) -> dict | None:
    """The dev run's choice for `cigan.rope.tracked_check`: the tracked fit under the gate that passes the most real
    paths at ≤ 2% shuffled (`choose`; ties: the either gate, the less strict)."""
    best = [c for g in ("either", "chamfer") if (c := choose(r, "tracked", gate=g)) is not None]
    return max(best, key=lambda c: c["real"]) if best else None


def write_report(args: Args, result: dict) -> None:
    """table.md and tradeoff.png; for a dev run also step_test.json, the tracked check's thresholds (when the run
    tracked and some pair meets the shuffled ceiling)."""
    if result["split"] == "dev" and (c := step_test_choice(result)) is not None:
        tracked_check.StepTest(subpixel.RopeProfile.from_dict(result["profile"]), c["one_poke"], c["residual"], c["gate"],
                 source=f"{args.out / 'results.json'}: dev real {100 * c['real']:.1f}%, shuffled "
                        f"{100 * c['shuffled']:.1f}%").save(args.out / "step_test.json")
    dev = json.loads(args.dev_results.read_text()) if args.dev_results is not None else None
    (args.out / "table.md").write_text(table(result, dev))
    figure(result, args.out / "tradeoff.png")


def main(args: Args) -> dict:
    if args.truth_only:
        result = json.loads((args.out / "results.json").read_text())
        result["truth_feasible"] = truth_feasible(args, result)
        write_json(args.out / "results.json", jsonable(result))
        write_report(args, result)
        return result
    if args.table_only:
        result = json.loads((args.out / "results.json").read_text())
        write_report(args, result)
        return result
    torch.set_num_threads(args.threads)
    data = dataset.load(args.data)
    held = check.held_out_runs(data)
    train_runs = np.setdiff1d(data.runs(), held)
    if args.split not in ("dev", "test") or not set(args.fits) <= set(FITS) or not args.fits \
            or not set(args.controls) <= set(CONTROLS) or not {"real path", "shuffled"} <= set(args.controls):
        raise SystemExit(f"rope_subpixel: --split is dev or test (got {args.split!r}); --fits are some of {FITS} "
                         f"(got {args.fits}); --controls some of {CONTROLS}, the real path and shuffled among them (got {args.controls})")
    cal = calibration(args, data, train_runs)
    if args.split == "dev":
        runs, reference, tk = dev_split(data, train_runs, args.calib_share, args.n_tasks, args.seed)
    else:  # rope_plans.py's tasks (its defaults: 5-9 hits apart) and reference
        runs, reference = held, data.subset(train_runs)
        tk = check.tasks(data, n=args.n_tasks, runs=held, seed=args.seed)
    params = tracked_check.data_params(data)
    nodes = data.nodes.astype(np.float64)
    starts, goals = nodes[tk[:, 0]], nodes[tk[:, 1]]
    shown = shown_frames(data, tk, args.n_frames, args.seed)
    pick = np.random.default_rng(args.seed).choice(len(reference), min(args.profile_frames, len(reference)),
                                                   replace=False)
    profile = subpixel.estimate_profile(reference.frames[pick], reference.nodes[pick])
    print(f"{len(tk)} {args.split} tasks (runs {runs[0]}-{runs[-1]}); one poke {cal.one_poke:.3f}, stay "
          f"{cal.stay:.3f}", flush=True)
    result = {"command": " ".join(sys.argv), "split": args.split, "runs": runs.tolist(), "tasks": tk.tolist(),
              "calibration": cal.to_dict(), "fits": list(args.fits),
              "profile": profile.to_dict(), "pokes": list(args.pokes), "residuals": list(args.residuals)}
    # Each fit's own bias, from the true states: once, on the real paths' frames (the shuffled plans show the same
    # frames in another order, and every frame is fitted on its own).
    real_flat = data.frames[shown["real path"]].reshape(-1, *data.frames.shape[1:])
    true_flat = nodes[shown["real path"]].reshape(-1, *nodes.shape[1:])
    from_truth = {"chamfer from truth": check.recover(real_flat, [true_flat], cal.link)[0],
                  "refined from truth": subpixel.refine(real_flat, true_flat, cal.link, profile)}
    from_truth = {k: curve_distance(v, true_flat) for k, v in from_truth.items()}
    end_frames = data.frames[tk[:, 0]], data.frames[tk[:, 1]]
    saved = {}
    for name in args.controls:
        idx = shown.get(name)
        if idx is not None:
            frames = data.frames[idx]
        else:
            make = check.crossfade if name == "crossfade" else check.stay_then_jump
            frames = np.stack([make(a, b, args.n_frames) for a, b in zip(*end_frames)])
        t0 = time.perf_counter()
        verdicts = check.check_plans(frames, starts, goals, reference, cal)
        t_check = time.perf_counter() - t0
        chamfer = np.stack([v.states for v in verdicts])  # (n, T, L, 2)
        flat = frames.reshape(-1, *frames.shape[2:])
        recovered, t_refine, t_track = {"chamfer": chamfer}, 0.0, 0.0
        if "refined" in args.fits:
            t0 = time.perf_counter()
            recovered["refined"] = subpixel.refine(flat, chamfer.reshape(-1, *chamfer.shape[2:]), cal.link,
                                                   profile).reshape(chamfer.shape)
            t_refine = time.perf_counter() - t0
        if "tracked" in args.fits:
            t0 = time.perf_counter()
            recovered["tracked"] = subpixel.track(frames, chamfer, starts, cal.link, profile, params)[0]
            t_track = time.perf_counter() - t0
        records = [plan_record(v) for v in verdicts]
        ok = gate_ok(records, cal)
        chamfer_frames_ok = np.stack([check.gate_passes(v.residual, v.unexplained, check.rope_area(v.states), cal)
                                      for v in verdicts])
        row = {"check_s": t_check, "refine_s": t_refine, "track_s": t_track, "n_frames": int(flat.shape[0]),
               "gate_ok": ok.tolist()}
        if idx is not None:  # frames of the data: their true states are known
            true = nodes[idx]
            err = {**{k: curve_distance(v, true) for k, v in recovered.items()}, **from_truth}
            row |= {"fit_error": {k: {"median": float(np.median(v)), "p90": float(np.percentile(v, 90)),
                                      "p99": float(np.percentile(v, 99))} for k, v in err.items()},
                    "true_steps": curve_distance(true[:, 1:], true[:, :-1]).tolist(),
                    "hits_per_step": hit_spans(data, idx).tolist()}
        for fit in args.fits:
            states = recovered[fit]
            saved[f"{name}/{fit}"] = states.astype(np.float32)
            num = step_numbers(states, starts, goals)
            either = (chamfer_frames_ok | frame_gate(frames, states, cal)).all(1)
            live = np.flatnonzero((ok | either) & (worst_step(num) <= max(args.pokes)))
            t0 = time.perf_counter()
            res = replay_residuals(states, num["steps"], live, cal.stay, params, args.seed) if args.replay \
                else np.zeros_like(num["steps"])
            row[fit] = {**{k: v.tolist() for k, v in num.items()}, "replay": res.tolist(),
                        "replay_s": time.perf_counter() - t0, "gate_ok_either": either.tolist(),
                        tradeoff_key("chamfer"): tradeoff(num, ok, res, args.pokes, args.residuals),
                        tradeoff_key("either"): tradeoff(num, either, res, args.pokes, args.residuals)}
            fit_err = f"fit error median {np.median(err[fit]):.4f}; " if idx is not None else ""
            print(f"  {name}, {fit}: {fit_err}gate passed {ok.mean():.0%} (chamfer) / {either.mean():.0%} "
                  f"(either); {len(live)} plans replayed in {row[fit]['replay_s']:.0f} s", flush=True)
        result[name] = row
        print(f"  {name}: check {t_check:.0f} s, refine {t_refine:.0f} s, track {t_track:.0f} s ({flat.shape[0]} "
              f"frames)", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "results.json", jsonable(result))
    # every fit's recovered states (float32), so that a later gate or step rule is read without fitting again
    np.savez_compressed(args.out / "states.npz", **saved)
    if True:
        for fit in args.fits:
            for gate in GATES:
                key = tradeoff_key(gate)
                print(f"{fit}, {gate} gate: real / shuffled passed, rows one poke, columns replay residual "
                      f"{list(args.residuals)}")
                for k, p in enumerate(args.pokes):
                    print(f"  {p:.3f}  " + "  ".join(f"{100 * result['real path'][fit][key][k][j]:3.0f}/"
                                                   f"{100 * result['shuffled'][fit][key][k][j]:<3.0f}"
                                                   for j in range(len(args.residuals))))
    write_report(args, result)
    return result


def figure(r: dict, path: Path) -> None:
    """Real against shuffled plans passed at every (one poke, residual) pair, per fit."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5))
    series = [(fit, gate) for fit in r["fits"] for gate in _gates(r, fit)]
    for (fit, gate), marker in zip(series, "os^vDP"):
        real = 100 * np.asarray(r["real path"][fit][tradeoff_key(gate)]).ravel()
        shuf = 100 * np.asarray(r["shuffled"][fit][tradeoff_key(gate)]).ravel()
        ax.scatter(shuf, real, marker=marker, alpha=0.6, label=f"{fit} states, {gate} gate")
    ax.axhline(90, color="grey", lw=0.8, ls="--")
    ax.axvline(2, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("shuffled plans passed (%)")
    ax.set_ylabel("real paths passed (%)")
    ax.set_title(f"{r['split']} tasks: each point one (one poke, replay residual) pair")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main(tyro.cli(Args))
