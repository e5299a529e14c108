"""Tune the exact check's one-poke and RMS thresholds on *dev* tasks, never on the 57 test tasks.

    python benchmarks/rope_check_dev.py --data runs/rope-data --out benchmarks/results/rope_check_dev

The 57 tasks of `benchmarks/rope_plans.py` come from the held-out runs (the last 20%); the check is calibrated on
the last 20% of the training runs. The dev tasks here come from the training runs just before those (the same
number of runs), with the remaining training runs as the check's reference, so no dev frame is a reference frame —
as no test frame is. On them the control plans — real paths, shuffled real paths, crossfades, stay-then-jump — are
checked once; the fits do not depend on the one-poke or the RMS threshold (only on the unexplained-brightness gate,
which is kept), so every threshold is then applied to the same recovered states without re-fitting.

With --replay (the default) every moving step of the real and shuffled plans that pass everything else is also
replayed through the simulator (`cigan.rope.poke_replay`: is it one poke?), on the recovered states and, for the
shuffled plans, on the true ones.

Writes `--out`/results.json (per plan: its steps, end errors, worst residual / unexplained / area; the true states'
largest steps and each task's run; the replay; the sweeps) and sweep.png (left: share of plans that pass against
the one-poke threshold, per control and RMS gate; right: real against shuffled plans passed, by the step size
alone and with the replay at each residual), and prints the sweeps. `--figure-only` redraws the figure.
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
from rope_plans import dev_runs  # noqa: E402
from rope_samples import calibration  # noqa: E402

from cigan.errors import CiganError  # noqa: E402
from cigan.io import jsonable, write_json  # noqa: E402
from cigan.rope import check, dataset  # noqa: E402
from cigan.rope.simulator import curve_distance  # noqa: E402


@dataclass
class Args:
    data: Path = Path("runs/rope-data")
    """The saved RopeData folder (`cigan data rope --runs 300 --seed 0`, the shipped model's data)."""
    n_tasks: int = 57
    """Dev tasks (fewer when the dev runs do not hold that many)."""
    n_frames: int = 10
    calibration: Path = Path("runs/rope-calibration.json")
    """rope_samples.py's cache of the check's calibration (the same thresholds rope_plans.py uses)."""
    calib_pairs: int = 200
    calib_share: float = 0.2
    seed: int = 0
    threads: int = 2
    pokes: tuple[float, ...] = tuple(np.round(np.arange(0.08, 0.1801, 0.005), 3))
    """One-poke thresholds swept."""
    gates: tuple[float, ...] = (1.0, 1.1, 1.2)
    """RMS gates swept, as multiples of the calibrated one."""
    replay: bool = True
    """Also ask of every moving step of the real and shuffled plans that pass every other test whether one simulated
    poke reproduces it (`cigan.rope.poke_replay`), on the recovered states and on the true ones."""
    residuals: tuple[float, ...] = (0.03, 0.04, 0.05, 0.06, 0.07, 0.08)
    """Poke-replay residuals swept (with --replay)."""
    out: Path = Path("benchmarks/results/rope_check_dev")
    figure_only: bool = False
    """Only redraw sweep.png from `--out`/results.json."""


def dev_split(data, train_runs: np.ndarray, share: float, n_tasks: int, seed: int):
    """(the dev runs, the reference — the other training runs —, up to `n_tasks` tasks in the dev runs: as many as
    they hold when fewer)."""
    dev = dev_runs(train_runs, share)
    n = n_tasks
    while True:  # the dev runs may hold fewer tasks than the test runs
        try:
            return dev, data.subset(np.setdiff1d(train_runs, dev)), check.tasks(data, n=n, runs=dev, seed=seed)
        except CiganError:
            n -= 1


def plan_record(v: check.PlanVerdict) -> dict:
    return {"steps": v.steps.tolist(), "start_error": v.start_error, "goal_error": v.goal_error,
            "max_residual": float(v.residual.max()), "max_unexplained": float(v.unexplained.max()),
            "min_area": float(check.rope_area(v.states).min()), "feasible": bool(v.feasible), "reason": v.reason}


def passes(rec: list[dict], cal: check.Calibration, one_poke: float, gate: float) -> np.ndarray:
    """(n,) whether each plan passes with these two thresholds (the unexplained and area gates as calibrated)."""
    out = []
    for r in rec:
        on = r["max_residual"] <= gate and r["max_unexplained"] <= cal.unexplained and r["min_area"] >= cal.min_area
        out.append(on and r["start_error"] <= one_poke and r["goal_error"] <= one_poke
                   and max(r["steps"], default=0.0) <= one_poke)
    return np.asarray(out)


def main(args: Args) -> dict:
    if args.figure_only:
        result = json.loads((args.out / "results.json").read_text())
        if "truth" not in result:  # results written before the truth was recorded: add it from the data
            data, tk = dataset.load(args.data), np.asarray(result["tasks"])
            result["truth"] = truth(data, tk, shown_frames(data, tk, args.n_frames, args.seed))
            write_json(args.out / "results.json", jsonable(result))
        figure(result, args.out / "sweep.png")
        return result
    torch.set_num_threads(args.threads)
    data = dataset.load(args.data)
    held = check.held_out_runs(data)
    train_runs = np.setdiff1d(data.runs(), held)
    cal = calibration(args, data, train_runs)
    dev, reference, tk = dev_split(data, train_runs, args.calib_share, args.n_tasks, args.seed)
    T = args.n_frames
    shown = shown_frames(data, tk, T, args.seed)
    plans = {
        "real path": data.frames[shown["real path"]],
        "shuffled": data.frames[shown["shuffled"]],
        "crossfade": np.stack([check.crossfade(data.frames[a], data.frames[b], T) for a, b in tk]),
        "stay then jump": np.stack([check.stay_then_jump(data.frames[a], data.frames[b], T) for a, b in tk]),
    }
    print(f"{len(tk)} dev tasks in training runs {dev[0]}-{dev[-1]}; reference {len(reference)} frames; calibrated "
          f"one poke {cal.one_poke:.3f}, RMS gate {cal.gate:.3f}", flush=True)
    nodes = data.nodes.astype(np.float64)
    records, t_check, states = {}, {}, {}
    for name, p in plans.items():
        t0 = time.perf_counter()
        verdicts = check.check_plans(p, nodes[tk[:, 0]], nodes[tk[:, 1]], reference, cal)
        t_check[name] = time.perf_counter() - t0
        records[name] = [plan_record(v) for v in verdicts]
        states[name] = np.stack([v.states for v in verdicts])
        print(f"  {name}: {100 * np.mean([v.feasible for v in verdicts]):.0f}% feasible as calibrated "
              f"({t_check[name]:.0f} s)", flush=True)
    sweep = {name: {f"{g:g}": [float(passes(rec, cal, p, g * cal.gate).mean()) for p in args.pokes]
                    for g in args.gates} for name, rec in records.items()}
    result = {"command": " ".join(sys.argv), "dev_runs": dev.tolist(), "tasks": tk.tolist(),
              "calibration": cal.to_dict(), "pokes": list(args.pokes), "gates": list(args.gates), "sweep": sweep,
              "check_s": t_check, "plans": records}
    result["truth"] = truth(data, tk, shown)
    if args.replay:
        result["replay"] = replay(args, data, cal, records, states, shown)
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "results.json", jsonable(result))
    print("one poke  " + "  ".join(f"{name[:10]:>10} x{g:g}" for name in records for g in args.gates))
    for k, p in enumerate(args.pokes):
        print(f"{p:8.3f}  " + "  ".join(f"{100 * sweep[name][f'{g:g}'][k]:12.0f}%"[-14:] for name in records
                                       for g in args.gates))
    figure(result, args.out / "sweep.png")
    return result


def shown_frames(data, tasks: np.ndarray, T: int, seed: int) -> dict[str, np.ndarray]:
    """The data frames (n, T) the real and the shuffled plan of each task show: `check.real_path`'s, and the same
    in `check.shuffled_order` (so data.frames of them are `real_path` and `shuffled_path`)."""
    real = np.stack([check.real_path(data, a, b, T)[1] for a, b in tasks])
    return {"real path": real,
            "shuffled": np.stack([row[check.shuffled_order(T, seed + k)] for k, row in enumerate(real)])}


def hit_spans(data, idx: np.ndarray) -> np.ndarray:
    """(n, T-1) hits between consecutive shown frames idx (n, T) of one run (any order)."""
    hits = np.cumsum(np.nan_to_num(data.actions[:, 3]) == 1)
    return np.abs(np.diff(hits[idx], axis=1))


def truth(data, tasks: np.ndarray, shown: dict[str, np.ndarray]) -> dict:
    """Per real / shuffled plan, from the true rope states of the frames it shows: its largest step (curve
    distance), the most hits a step spans, and the task's run — what a failing real path's recovered steps are
    read against, and which tasks share a run (tasks of one run overlap, so their verdicts are not independent)."""
    nodes = data.nodes.astype(np.float64)
    out = {"run": data.run[tasks[:, 0]].tolist()}
    for name, idx in shown.items():
        n = nodes[idx]
        out[name] = {"true_max_step": curve_distance(n[:, 1:], n[:, :-1]).max(1).tolist(),
                     "max_hits_per_step": hit_spans(data, idx).max(1).tolist()}
    return out


def replay(args: Args, data, cal: check.Calibration, records: dict, states: dict, shown: dict) -> dict:
    """Poke-replay residuals of the moving steps of the real and shuffled plans that pass the gate, the ends and
    the largest one-poke threshold swept; per plan, the largest over its steps on the recovered states, and for the
    shuffled plans also on the true states, with the hits each step spans in the data."""
    from cigan.rope.poke_replay import poke_residual

    nodes = data.nodes.astype(np.float64)
    top = max(args.pokes)
    out = {"residuals": list(args.residuals)}
    for name in ("real path", "shuffled"):
        rec = records[name]
        live = np.flatnonzero(passes(rec, cal, top, cal.gate))  # the plans only the step test can still fail
        t0 = time.perf_counter()
        s = states[name][live]
        steps = np.asarray([rec[k]["steps"] for k in live], np.float64).reshape(len(live), s.shape[1] - 1)
        moving = steps >= cal.stay
        a, b = s[:, :-1][moving], s[:, 1:][moving]
        r_rec = np.zeros_like(steps)
        if moving.any():
            r_rec[moving] = poke_residual(a, b, seed=args.seed)[0]
        row = {"plans": live.tolist(), "max_residual": r_rec.max(1, initial=0.0).tolist()}
        idx = shown[name][live]
        span = hit_spans(data, idx)
        row["max_hits_per_step"] = span.max(1, initial=0).tolist()
        if name == "shuffled":  # the truth: is every step of these plans one poke of the simulator?
            t_a, t_b = nodes[idx[:, :-1]], nodes[idx[:, 1:]]
            moved = span > 0
            r_true = np.zeros_like(steps)
            if moved.any():
                r_true[moved] = poke_residual(t_a[moved], t_b[moved], seed=args.seed)[0]
            row["max_true_residual"] = r_true.max(1, initial=0.0).tolist()
        row["s"] = time.perf_counter() - t0
        row["n_steps_replayed"] = int(moving.sum())
        # the step test with both thresholds: the largest recovered step ≤ one poke and every replay ≤ residual
        max_step, max_res = steps.max(1, initial=0.0), r_rec.max(1, initial=0.0)
        row["sweep"] = {f"{p:g}": [float(((max_step <= p) & (max_res <= r)).sum() / len(rec)) for r in args.residuals]
                        for p in args.pokes}
        out[name] = row
        print(f"  replay {name}: {len(live)} plans, {row['n_steps_replayed']} steps in {row['s']:.0f} s", flush=True)
    print("one poke  " + "  ".join(f"real≤{r:g} shuf≤{r:g}" for r in args.residuals))
    for p in args.pokes:
        print(f"{p:8.3f}  " + "  ".join(f"{100 * out['real path']['sweep'][f'{p:g}'][k]:7.0f}% "
                                        f"{100 * out['shuffled']['sweep'][f'{p:g}'][k]:7.0f}%"
                                        for k in range(len(args.residuals))))
    return out


def figure(r: dict, path: Path) -> None:
    """Left: share of dev plans that pass against the one-poke threshold. Right: the trade-off — real paths passed
    against shuffled paths passed — of the step test alone and with the poke replay at each residual, the issue's
    floors (real ≥ 90%, shuffled ≤ 2%) shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, tr) = plt.subplots(1, 2, figsize=(12, 4.5))
    pokes = r["pokes"]
    for name, by_gate in r["sweep"].items():
        for g, share in by_gate.items():
            ax.plot(pokes, 100 * np.asarray(share), label=f"{name}, RMS gate × {g}",
                    ls="-" if g == "1" else ":" if g == "1.1" else "--")
    cal = r["calibration"]
    ax.axvline(cal["one_poke"], color="grey", lw=0.8)
    ax.text(cal["one_poke"], 50, " calibrated", color="grey", fontsize=8)
    ax.set_xlabel("one-poke threshold (curve distance, table units)")
    ax.set_ylabel("dev plans that pass the exact check (%)")
    ax.set_title(f"{len(r['tasks'])} dev tasks (training runs {r['dev_runs'][0]}-{r['dev_runs'][-1]})", fontsize=10)
    ax.legend(fontsize=7)
    real, shuf = (100 * np.asarray(r["sweep"][n]["1"]) for n in ("real path", "shuffled"))
    tr.plot(shuf, real, "k.-", label="step size alone (one-poke threshold swept)")
    if "replay" in r:
        rp = r["replay"]
        for k, res in enumerate(rp["residuals"]):
            x = [100 * rp["shuffled"]["sweep"][f"{p:g}"][k] for p in pokes]
            y = [100 * rp["real path"]["sweep"][f"{p:g}"][k] for p in pokes]
            tr.plot(x, y, ".-", alpha=0.7, label=f"+ one simulated poke replays each step to ≤ {res:g}")
    tr.axhspan(90, 100, xmin=0, xmax=2 / 20, color="green", alpha=0.15)
    tr.text(0.3, 91, "floors", fontsize=8, color="green")
    tr.set_xlim(0, 20)
    tr.set_ylim(0, 100)
    tr.set_xlabel("shuffled real paths that pass (%)")
    tr.set_ylabel("real paths that pass (%)")
    tr.set_title("the trade-off, at the calibrated RMS gate", fontsize=10)
    tr.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main(tyro.cli(Args))
