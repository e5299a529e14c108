"""The shuffled control with more than one shuffle a task: how often does the tracked check pass a real path whose
inner frames are in random order, and how often is such a shuffle a feasible path after all?

    python benchmarks/rope_shuffles.py --data DATA --shuffles 3 --out benchmarks/results/rope_shuffles

The benchmark's shuffled control (`rope_plans.py`, `rope_subpixel.py --split test`) is one shuffle per task: 2 of
the 57 pass the tracked check, one plan over the floor of 2%, and one of the two is feasible on its true states. One
shuffle a task is a small sample. Here each of the 57 test tasks (rope_plans.py's: held-out runs, 5-9 hits apart)
gets the benchmark's shuffle (j = 0, seed k for task k, `check.shuffled_order`) and `--shuffles` more (seed
1000·j + k, j = 1…). Each shuffled plan is

* checked by the tracked check at dev's thresholds (`--step-test`, as `rope_plans.py --step-test`; the gate
  calibrated on training runs as rope_plans.py calibrates it; the training runs as the fits' reference), and
* judged on its frames' **true** states by the same step test (every step within one poke, every moving step
  replayed through the simulator to within the residual): what a judge with a perfect fit would pass.

Reported: the share passed, the share feasible on the true states, and the false passes (passed, infeasible on the
true states) among the infeasible shuffles, each with a 95% interval over tasks resampled (a task's shuffles stay
together). Each shuffle set is saved as it finishes (`--out`/results.json); a rerun skips the sets already there for
the same tasks and thresholds. Cost: about 1 s a frame and 1 s a replayed step on one thread (57 plans ≈ 10 min).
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
from rope_check_dev import shown_frames  # noqa: E402
from rope_samples import calibration  # noqa: E402
from rope_subpixel import true_step_test  # noqa: E402

from cigan.errors import CiganError  # noqa: E402
from cigan.io import jsonable, write_json  # noqa: E402
from cigan.rope import check, dataset  # noqa: E402
from cigan.rope.tracked_check import StepTest, check_plans_tracked, data_params  # noqa: E402

STEP_TEST = Path("benchmarks/results/rope_subpixel_gate/dev/step_test.json")


@dataclass
class Args:
    data: Path = Path("runs/rope-data")
    """The saved RopeData folder (`cigan data rope --runs 300 --seed 0`, the benchmark's data)."""
    shuffles: int = 3
    """Shuffle sets beyond the benchmark's own (j = 0, always included)."""
    step_test: Path = STEP_TEST
    """The tracked check's thresholds (dev's choice)."""
    n_tasks: int = 57
    n_frames: int = 10
    calibration: Path = Path("runs/rope-calibration.json")
    """rope_samples.py's cache of the check's calibration (the thresholds rope_plans.py uses)."""
    calib_pairs: int = 200
    calib_share: float = 0.2
    seed: int = 0
    threads: int = 1
    bootstrap: int = 10_000
    out: Path = Path("benchmarks/results/rope_shuffles")


def shuffle_seed(j: int, base: int = 0) -> int:
    """The shuffle seed of set j for task 0 (task k adds k): set 0 is the benchmark's own shuffle."""
    return base + 1000 * j


def interval(x: np.ndarray, rng: np.random.Generator, n: int, mask: np.ndarray | None = None) -> list[float]:
    """95% interval of the share of True in x (sets, tasks) over tasks resampled; `mask` (same shape) restricts
    the share to its True entries."""
    m = np.ones_like(x, bool) if mask is None else mask
    idx = rng.integers(0, x.shape[1], (n, x.shape[1]))
    num = (x & m)[:, idx].sum(axis=(0, 2))
    den = m[:, idx].sum(axis=(0, 2))
    share = num / np.maximum(den, 1)
    return [float(np.percentile(share, 2.5)), float(np.percentile(share, 97.5))]


def summarise(sets: list[dict], n_boot: int, seed: int) -> dict:
    passed = np.array([s["passed"] for s in sets], bool)
    truth = np.array([s["truth_feasible"] for s in sets], bool)
    rng = np.random.default_rng(seed)
    infeasible = ~truth
    return {"plans": int(passed.size), "sets": len(sets),
            "passed": int(passed.sum()), "passed_share": float(passed.mean()),
            "passed_interval": interval(passed, rng, n_boot),
            "truth_feasible": int(truth.sum()), "truth_feasible_share": float(truth.mean()),
            "false_passes": int((passed & infeasible).sum()), "infeasible": int(infeasible.sum()),
            "false_pass_share": float((passed & infeasible).sum() / max(infeasible.sum(), 1)),
            "false_pass_interval": interval(passed, rng, n_boot, infeasible),
            "missed_feasible": int((~passed & truth).sum()),
            "per_set_passed": [int(p.sum()) for p in passed]}


def table(r: dict) -> str:
    s = r["summary"]
    pct = lambda v: f"{100 * v:.1f}%"  # noqa: E731
    lines = [f"# The shuffled control, {s['sets']} shuffles a task ({r['n_tasks']} test tasks)", "",
             f"`{r['command']}`", "",
             f"Tracked check at one poke {r['step_test']['one_poke']:g}, replay residual "
             f"{r['step_test']['replay_residual']:g}, {r['step_test']['gate']} gate (`{r['step_test']['file']}`).", "",
             "| shuffle set | seeds | passed | feasible on true states | false passes (passed, infeasible) |",
             "|---|---|---|---|---|"]
    for st in r["sets"]:
        p, t = np.asarray(st["passed"]), np.asarray(st["truth_feasible"])
        lines.append(f"| {st['set']}{' (the benchmark’s)' if st['set'] == 0 else ''} | {st['seed']}+k | "
                     f"{int(p.sum())} / {len(p)} | {int(t.sum())} | {int((p & ~t).sum())} of {int((~t).sum())} |")
    lo, hi = s["passed_interval"]
    flo, fhi = s["false_pass_interval"]
    lines += ["", f"**All {s['plans']} shuffled plans: {s['passed']} passed, {pct(s['passed_share'])} "
              f"(95% over tasks {pct(lo)} – {pct(hi)}); {s['truth_feasible']} feasible on their true states "
              f"({pct(s['truth_feasible_share'])}); false passes {s['false_passes']} of the {s['infeasible']} "
              f"infeasible, {pct(s['false_pass_share'])} ({pct(flo)} – {pct(fhi)}); feasible shuffles the check "
              f"failed: {s['missed_feasible']}.**", "",
              f"Seconds: {r['seconds']:.0f} on {r['threads']} thread(s)."]
    return "\n".join(lines) + "\n"


def main(args: Args) -> dict:
    if args.shuffles < 0:
        raise CiganError(f"--shuffles must be ≥ 0, got {args.shuffles}")
    st = StepTest.load(args.step_test)
    torch.set_num_threads(args.threads)
    data = dataset.load(args.data)
    if data.nodes is None:
        raise CiganError(f"--data {str(args.data)!r} has no ground-truth rope states (nodes.npy): generated data only")
    held = check.held_out_runs(data)
    train_runs = np.setdiff1d(data.runs(), held)
    reference = data.subset(train_runs)
    cal = calibration(args, data, train_runs)
    tk = check.tasks(data, n=args.n_tasks, runs=held, seed=args.seed)
    params = data_params(data)
    nodes = data.nodes.astype(np.float64)
    starts, goals = nodes[tk[:, 0]], nodes[tk[:, 1]]
    key = {"tasks": tk.tolist(), "step_test": {k: v for k, v in st.to_dict().items() if k != "profile"},
           "calibration": cal.to_dict(), "n_frames": args.n_frames}
    path = args.out / "results.json"
    old = json.loads(path.read_text()) if path.is_file() else {}
    sets = [s for s in old.get("sets", []) if old.get("key") == key and s["set"] <= args.shuffles]
    done = {s["set"] for s in sets}
    t_all = time.perf_counter() - sum(s["seconds"] for s in sets)
    print(f"{len(tk)} test tasks; tracked check at one poke {st.one_poke:g}, residual {st.replay_residual:g}; "
          f"{len(done)} shuffle set(s) already done", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    for j in range(args.shuffles + 1):
        if j in done:
            continue
        t0 = time.perf_counter()
        shown = shown_frames(data, tk, args.n_frames, shuffle_seed(j, args.seed))["shuffled"]
        verdicts = check_plans_tracked(data.frames[shown], starts, goals, reference, cal, st, params, seed=args.seed)
        ok, worst = true_step_test(nodes[shown], st.one_poke, st.replay_residual, cal.stay, params, args.seed)
        passed = [bool(v.feasible) for v in verdicts]
        sets.append({"set": j, "seed": shuffle_seed(j, args.seed), "passed": passed, "truth_feasible": ok.tolist(),
                     "true_max_replay": worst.tolist(), "reasons": [v.reason for v in verdicts],
                     "seconds": time.perf_counter() - t0})
        sets.sort(key=lambda s: s["set"])
        print(f"set {j}: {sum(passed)} of {len(passed)} passed, {int(ok.sum())} feasible on their true states, "
              f"false passes {sum(p and not t for p, t in zip(passed, ok))} ({time.perf_counter() - t0:.0f} s)",
              flush=True)
        write_json(path, jsonable({"command": " ".join(sys.argv), "key": key, "sets": sets}))
    result = {"command": " ".join(sys.argv), "key": key, "n_tasks": len(tk), "sets": sets,
              "step_test": {**key["step_test"], "file": str(args.step_test)},
              "summary": summarise(sets, args.bootstrap, args.seed), "threads": args.threads,
              "seconds": time.perf_counter() - t_all}
    write_json(path, jsonable(result))
    (args.out / "table.md").write_text(table(result))
    print(table(result), flush=True)
    return result


if __name__ == "__main__":
    try:
        main(tyro.cli(Args))
    except CiganError as e:
        sys.exit(f"error: {e}")
