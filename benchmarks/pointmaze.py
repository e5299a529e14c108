"""The PointMaze table: Causal InfoGAN (both protocols), K-means, temporal K-means and the replay graph on a
PointMaze map (MuJoCo data, `cigan.domains.pointmaze`), every seed on the fixed test pairs, judged by the oracle.

    python benchmarks/pointmaze.py --maze umaze --seeds 3                   # runs what is missing, writes the table
    python benchmarks/pointmaze.py --maze umaze --methods cigan             # one row (e.g. one process per core)
    python benchmarks/pointmaze.py --maze umaze --table-only                # results/pointmaze/umaze.md from JSON

Causal InfoGAN: one model per seed with the defaults (GAN, then the reachability critic; one run, no restarts, as
benchmarks/imagined.py), and the SAME model scored under both protocols — imagined (the hallucinated graph + critic)
and data (the Q-label data graph + routes). The other rows are `cigan.evaluation.evaluate` runs (k chosen on dev,
every seed scored on test): the clustering baselines in both protocols (centroid plans / routes), the replay graph
in the data protocol. The data are the maze's default dataset (collected on first use, one for every seed).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tyro

from cigan.causal_infogan import CausalInfoGAN
from cigan.data import Dataset
from cigan.domains import make_domain
from cigan.evaluation import evaluate
from cigan.evaluation.metrics import score
from cigan.evaluation.pairs import evaluation_set
from cigan.io import write_atomic, write_json
from cigan.names import PROTOCOLS

RESULTS = Path(__file__).parent / "results" / "pointmaze"
ROWS = [("cigan", "imagined", "Causal InfoGAN: hallucinated graph + critic"),
        ("kmeans", "imagined", "K-means: centroid plans"),
        ("temporal-kmeans", "imagined", "temporal K-means: centroid plans"),
        ("cigan", "data", "Causal InfoGAN: data graph + routes"),
        ("kmeans", "data", "K-means + routes"),
        ("temporal-kmeans", "data", "temporal K-means + routes"),
        ("replay-graph", "data", "replay graph (no learning)")]


@dataclass
class Args:
    maze: str = "umaze"
    """umaze, medium or large."""
    seeds: int = 3
    methods: list[str] = field(default_factory=lambda: ["cigan", "kmeans", "temporal-kmeans", "replay-graph"])
    table_only: bool = False


def _path(maze: str, method: str, protocol: str, seed: int | None = None) -> Path:
    return RESULTS / (f"{maze}_{method}_seed{seed}.json" if seed is not None else f"{maze}_{method}_{protocol}.json")


def run_cigan(maze: str, seeds: int) -> None:
    domain = make_domain(f"pointmaze:{maze}")
    test = evaluation_set(domain, "test")
    for seed in range(seeds):
        path = _path(maze, "cigan", "", seed)
        if path.exists():
            continue
        t0 = time.perf_counter()
        model = CausalInfoGAN(domain, seed=seed, progress=False).fit(Dataset.generate(domain, seed))
        fit = time.perf_counter() - t0
        out = {"maze": maze, "seed": seed, "fit_time_s": fit, "protocols": {}}
        for protocol in PROTOCOLS:
            planner = model.with_options(protocol=protocol)
            t0 = time.perf_counter()
            metrics, _ = score(domain, test, planner.plan_observations(test.starts, test.goals))
            out["protocols"][protocol] = {**metrics, "plan_time_s": time.perf_counter() - t0}
        write_json(path, out)
        print(f"cigan seed {seed}: imagined {100 * out['protocols']['imagined']['feasibility']:.1f}%, data "
              f"{100 * out['protocols']['data']['feasibility']:.1f}% (fit {fit:.0f} s)", flush=True)


def run_harness(maze: str, method: str, seeds: int) -> None:
    domain = make_domain(f"pointmaze:{maze}")
    for protocol in (("data",) if method == "replay-graph" else PROTOCOLS):
        path = _path(maze, method, protocol)
        if path.exists() and json.loads(path.read_text())["n_seeds"] >= seeds:
            continue
        t0 = time.perf_counter()
        result = evaluate(domain, method, seeds, protocol=protocol, progress=False)
        result["wall_time_s"] = time.perf_counter() - t0
        write_json(path, result)
        print(f"{method} {protocol}: {100 * result['feasibility_mean']:.1f}% (k {result['selected']}, "
              f"{result['wall_time_s']:.0f} s)", flush=True)


def _row(maze: str, method: str, protocol: str) -> tuple[list[float], list[float], dict] | None:
    """(test feasibility per seed, fit time per seed, selected hyper-parameters), or None if not run."""
    if method == "cigan":
        runs = [json.loads(p.read_text()) for p in sorted(RESULTS.glob(f"{maze}_cigan_seed*.json"))]
        if not runs:
            return None
        return [r["protocols"][protocol]["feasibility"] for r in runs], [r["fit_time_s"] for r in runs], {}
    path = _path(maze, method, protocol)
    if not path.exists():
        return None
    r = json.loads(path.read_text())
    return [e["feasibility"] for e in r["seeds"]], [e["fit_time_s"] for e in r["seeds"]], r["selected"]


def _seconds(t: float) -> str:
    return f"{t:.1f}" if t < 10 else f"{t:.0f}"


def table(maze: str) -> str:
    domain = make_domain(f"pointmaze:{maze}")
    test = evaluation_set(domain, "test")
    lines = [f"PointMaze {maze}: test feasibility (share of the {len(test)} fixed test pairs planned feasibly by "
             f"the oracle; {100 * test.reachable.mean():.0f}% of them reachable), mean ± std over seeds, every seed "
             f"in brackets. Made by `python benchmarks/pointmaze.py --maze {maze}`.", "",
             "| method | protocol | test feasibility | seeds | train time per run |", "|---|---|---|---|---|"]
    for method, protocol, label in ROWS:
        row = _row(maze, method, protocol)
        if row is None:
            lines.append(f"| {label} | {protocol} | not run | - | - |")
            continue
        f, t, selected = row
        k = f", k={selected['n_clusters']}" if "n_clusters" in selected else ""
        lines.append(f"| {label} | {protocol} | **{100 * np.mean(f):.1f}%** ± {100 * np.std(f):.1f}{k} "
                     f"({' '.join(f'{100 * x:.1f}' for x in f)}) | {len(f)} | {_seconds(min(t))}–{_seconds(max(t))} s |")
    return "\n".join(lines) + "\n"


def main(args: Args) -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    if not args.table_only:
        for method in args.methods:
            run_cigan(args.maze, args.seeds) if method == "cigan" else run_harness(args.maze, method, args.seeds)
    text = table(args.maze)
    write_atomic(RESULTS / f"{args.maze}.md", text.encode())
    print(text)


if __name__ == "__main__":
    main(tyro.cli(Args))
