"""Intervals for the rope benchmark's pass rates that respect how its tasks cluster: resample runs, not tasks.

    python benchmarks/rope_intervals.py                      # the committed results named in SOURCES
    python benchmarks/rope_intervals.py --out benchmarks/results/rope_intervals.md

The 57 tasks of `benchmarks/rope_plans.py` come from few held-out runs (17 of 60: a task needs 5–9 hits and ≥ 0.25
between its ends), and tasks of one run overlap, so they pass or fail together. Each interval here is a 95%
percentile bootstrap over the runs: draw the runs with replacement, keep all their tasks, recompute the rate. A
model's seeds were checked on the same tasks, so their mean is resampled with the same runs (paired), and so is
the difference between two models' means. Reads `per_task.feasible` and `tasks` of each results.json (all must
share one task list) and writes a markdown table.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tyro

from cigan.errors import CiganError
from cigan.io import write_atomic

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
PAIRS = (("Causal InfoGAN", "DCGAN"), ("Causal InfoGAN", "InfoGAN"))


@dataclass
class Args:
    results: Path = RESULTS
    """Folder the SOURCES' paths are relative to."""
    resamples: int = 10_000
    seed: int = 0
    out: Path | None = None
    """Also write the table here (markdown)."""


def load(args: Args) -> tuple[np.ndarray, dict[str, list[np.ndarray]]]:
    """(the tasks' runs (n,), per label the feasible flags (n,) of each seed)."""
    tasks, flags = None, {}
    for (label, _), (folder, method) in SOURCES.items():
        path = args.results / folder / "results.json"
        if not path.is_file():
            raise CiganError(f"{path}: not found (run benchmarks/rope_plans.py for {label} first)")
        r = json.loads(path.read_text())
        if method not in r.get("per_task", {}) or "feasible" not in r["per_task"][method]:
            raise CiganError(f"{path}: no per-task exact-check verdicts for {method!r}")
        t = np.asarray(r["tasks"])
        held = r.get("held_out_runs")
        if held is not None and not np.isin(t[:, 0] // FRAMES_PER_RUN, held).all():
            raise CiganError(f"{path}: its tasks' runs (start frame // {FRAMES_PER_RUN}) are not its held-out runs: "
                             f"its data does not have {FRAMES_PER_RUN} frames a run")
        if tasks is None:
            tasks = t
        elif not np.array_equal(t, tasks):
            raise CiganError(f"{path}: its tasks differ from the other results' (the intervals pair the same tasks)")
        flags.setdefault(label, []).append(np.asarray(r["per_task"][method]["feasible"], bool))
    return tasks[:, 0] // FRAMES_PER_RUN, flags


def bootstrap(runs: np.ndarray, flags: dict[str, list[np.ndarray]], n: int, seed: int) -> dict:
    """Per label: the mean over seeds of the pass rate and its 95% interval over resampled runs; per pair of
    PAIRS the difference of the means and its interval, with the same resampled runs."""
    ids, inv = np.unique(runs, return_inverse=True)
    R = len(ids)
    rng = np.random.default_rng(seed)
    counts = np.stack([np.bincount(rng.integers(0, R, R), minlength=R) for _ in range(n)])  # (n, R) run weights
    w = counts[:, inv].astype(np.float64)  # (n, tasks): each task weighted by its run's draws
    means = {}
    out = {"n_tasks": int(len(runs)), "n_runs": int(R), "tasks_per_run_max": int(np.bincount(inv).max()),
           "resamples": n, "rows": {}, "differences": {}}
    for label, seeds in flags.items():
        f = np.stack(seeds).astype(np.float64)  # (S, tasks)
        boot = (w @ f.T / w.sum(1, keepdims=True)).mean(1)  # (n,) mean over seeds of the resampled rates
        means[label] = boot
        out["rows"][label] = {"seeds": len(seeds), "per_seed": f.mean(1).tolist(), "mean": float(f.mean()),
                              "low": float(np.percentile(boot, 2.5)), "high": float(np.percentile(boot, 97.5))}
    for a, b in PAIRS:
        if a in means and b in means:
            d = means[a] - means[b]
            point = out["rows"][a]["mean"] - out["rows"][b]["mean"]
            out["differences"][f"{a} − {b}"] = {"mean": point, "low": float(np.percentile(d, 2.5)),
                                                "high": float(np.percentile(d, 97.5))}
    return out


def table(r: dict, command: str) -> str:
    pc = lambda x: f"{100 * x:.1f}%"
    lines = [f"# Rope benchmark: pass rates with intervals over runs", "",
             f"`{command}` — {r['n_tasks']} tasks from {r['n_runs']} runs (at most {r['tasks_per_run_max']} a run); "
             f"95% percentile bootstrap over the runs, {r['resamples']:,} resamples; a model's seeds share the tasks, "
             f"so they are resampled together.", "",
             "| method | seeds | exact check: feasible, per seed | mean | 95% interval (runs resampled) |",
             "|---|---|---|---|---|"]
    for label, row in r["rows"].items():
        lines.append(f"| {label} | {row['seeds']} | {' / '.join(pc(x) for x in row['per_seed'])} | {pc(row['mean'])} | "
                     f"{pc(row['low'])} – {pc(row['high'])} |")
    lines += ["", "| difference of the means | value | 95% interval |", "|---|---|---|"]
    for k, d in r["differences"].items():
        lines.append(f"| {k} | {100 * d['mean']:+.1f} pts | {100 * d['low']:+.1f} – {100 * d['high']:+.1f} pts |")
    return "\n".join(lines) + "\n"


def main(args: Args) -> dict:
    runs, flags = load(args)
    r = bootstrap(runs, flags, args.resamples, args.seed)
    text = table(r, "python benchmarks/rope_intervals.py" + "".join(f" {a}" for a in sys.argv[1:]))
    print(text)
    if args.out is not None:
        write_atomic(args.out, text.encode())
    return r


if __name__ == "__main__":
    try:
        main(tyro.cli(Args))
    except CiganError as e:
        raise SystemExit(f"error: {e}")
