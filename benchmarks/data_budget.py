"""Data-budget curve: test feasibility against the number of training walks, learned abstractions beside the
replay graph that learns nothing — where, if anywhere, does a learned abstraction beat the raw data?

    pip install -e ".[bench]"        # matplotlib, for the figure
    python benchmarks/data_budget.py --domains tunnels maze:serpentine --seeds 3       # all methods
    python benchmarks/data_budget.py --methods replay-graph kmeans temporal-kmeans     # the fast ones
    python benchmarks/data_budget.py --plot-only                                      # figure + table from JSON

Each (domain, method, walks, seed) is one fit on the first `walks` walks of that seed's data (the domain's own
walk length) and one score on the domain's fixed test pairs, stored as results/data_budget/*.json; the figure
(results/data_budget.png) and the table (results/data_budget.md) are made from every stored file. The clustering
baselines choose k on the dev pairs per budget (k ≤ the number of observations / 4); Causal InfoGAN runs its
defaults once per seed (no restarts) and the same trained model is scored in both protocols; on all of a seed's
walks that model is the imagined benchmark's (benchmarks/imagined.py), whose stored scores are used.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tyro

from cigan.data import Dataset
from cigan.domains import make_domain
from cigan.evaluation.metrics import score
from cigan.evaluation.methods import CLUSTER_COUNTS, method_options, method_spec
from cigan.evaluation.pairs import evaluation_set
from cigan.io import write_atomic, write_json

RESULTS = Path(__file__).parent / "results" / "data_budget"
IMAGINED = Path(__file__).parent / "results" / "imagined"
METHODS = ("replay-graph", "kmeans", "temporal-kmeans", "cigan")
CURVES = {"replay-graph": "replay graph (data, no learning)", "kmeans": "K-means, centroids (imagined)",
          "kmeans+routes": "K-means + routes (data)", "temporal-kmeans": "temporal K-means, centroids (imagined)",
          "temporal-kmeans+routes": "temporal K-means + routes (data)",
          "cigan-imagined": "Causal InfoGAN, imagined", "cigan-data": "Causal InfoGAN, data graph + routes"}


@dataclass
class Args:
    domains: list[str] = field(default_factory=lambda: ["tunnels", "maze:serpentine"])
    walks: list[int] = field(default_factory=lambda: [10, 25, 50, 100, 250, 1000])
    seeds: int = 3
    methods: list[str] = field(default_factory=lambda: list(METHODS))
    """Of: replay-graph, kmeans, temporal-kmeans (each in both protocols), cigan (both protocols)."""
    plot_only: bool = False
    force: bool = False
    """Rerun cells whose JSON exists."""


def subset(data: Dataset, domain, walks: int, seed: int) -> Dataset:
    """The first `walks` walks of the seed's data, with their own training pairs (never across walks)."""
    return Dataset.from_trajectories(domain, data.trajectories[:walks], seed)


def _feasibility(domain, split, model) -> float:
    pairs = evaluation_set(domain, split)
    return float(score(domain, pairs, model.plan_observations(pairs.starts, pairs.goals))[0]["feasibility"])


def run_cell(domain, method: str, data: Dataset, seed: int) -> dict[str, dict]:
    """{curve name: {"test": feasibility, "fit_time_s": ..., ...}} for one method on one data budget."""
    out: dict[str, dict] = {}
    spec = method_spec(method)
    if method == "replay-graph":
        t0 = time.perf_counter()
        model = spec.make(domain, seed=seed).fit(data)
        out["replay-graph"] = {"test": _feasibility(domain, "test", model), "fit_time_s": time.perf_counter() - t0}
    elif method == "cigan":
        t0 = time.perf_counter()
        model = spec.make(domain, seed=seed, restarts=1, protocol="imagined").fit(data)
        fit = time.perf_counter() - t0
        out["cigan-imagined"] = {"test": _feasibility(domain, "test", model), "fit_time_s": fit}
        out["cigan-data"] = {"test": _feasibility(domain, "test", model.with_options(protocol="data")),
                             "fit_time_s": fit}
    else:  # a clustering baseline: k on dev per protocol, from the counts the data can support
        counts = [k for k in CLUSTER_COUNTS if k <= len(data.observations) // 4] or CLUSTER_COUNTS[:1]
        for protocol, curve in (("imagined", method), ("data", f"{method}+routes")):
            best = None
            for k in counts:
                t0 = time.perf_counter()
                model = spec.make(domain, seed=seed, n_clusters=k, **method_options(method, protocol)).fit(data)
                fit = time.perf_counter() - t0
                dev = _feasibility(domain, "dev", model)
                if best is None or dev > best[0]:
                    best = (dev, k, model, fit)
            dev, k, model, fit = best
            out[curve] = {"test": _feasibility(domain, "test", model), "dev": dev, "n_clusters": k, "fit_time_s": fit}
    return out


def from_imagined_benchmark(domain: str, data: Dataset, full: Dataset, seed: int) -> dict[str, dict] | None:
    """Causal InfoGAN on ALL of the seed's walks is the imagined benchmark's model of that seed (the same data,
    seed and recipe: `benchmarks/imagined.py`), so its stored scores are taken instead of a second training
    (None when that benchmark has not run the seed)."""
    path = IMAGINED / f"{domain.replace(':', '-')}_seed{seed}.json"
    if len(data.trajectories) != len(full.trajectories) or not path.is_file():
        return None
    r = json.loads(path.read_text())
    return {curve: {"test": r["planners"][planner]["test"]["feasibility"], "fit_time_s": r["fit_time_s"],
                    "from": str(path.relative_to(RESULTS.parents[1]))}
            for curve, planner in (("cigan-imagined", "imagined"), ("cigan-data", "data"))}


def _path(domain: str, method: str, walks: int, seed: int) -> Path:
    return RESULTS / f"{domain.replace(':', '-')}_{method}_w{walks}_s{seed}.json"


def collect() -> dict:
    """{domain: {curve: {walks: [test feasibility per seed]}}} from every stored cell."""
    table: dict = {}
    for p in sorted(RESULTS.glob("*.json")):
        r = json.loads(p.read_text())
        for curve, v in r["curves"].items():
            table.setdefault(r["domain"], {}).setdefault(curve, {}).setdefault(r["walks"], []).append(v["test"])
    return table


def markdown(table: dict) -> str:
    lines = []
    for domain, curves in table.items():
        walks = sorted({w for c in curves.values() for w in c})
        lines += [f"**{domain}** (test feasibility, mean over seeds; every seed in brackets)", "",
                  "| method | " + " | ".join(f"{w} walks" for w in walks) + " |", "|---" * (len(walks) + 1) + "|"]
        for curve in CURVES:
            if curve not in curves:
                continue
            cells = [f"{100 * np.mean(v):.1f}% ({' '.join(f'{100 * x:.0f}' for x in v)})" if (v := curves[curve].get(w))
                     else "-" for w in walks]
            lines.append(f"| {CURVES[curve]} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def plot(table: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(table), figsize=(6 * len(table), 4.2), squeeze=False)
    for ax, (domain, curves) in zip(axes[0], table.items()):
        for curve, label in CURVES.items():
            if curve not in curves:
                continue
            w = sorted(curves[curve])
            m = np.array([np.mean(curves[curve][x]) for x in w]) * 100
            s = np.array([np.std(curves[curve][x]) for x in w]) * 100
            style = "--" if "routes" in curve or curve in ("replay-graph", "cigan-data") else "-"
            ax.errorbar(w, m, yerr=s, label=label, linestyle=style, marker="o", capsize=3)
        ax.set_xscale("log")
        ax.set_xlabel("training walks")
        ax.set_ylabel("test feasibility (%)")
        ax.set_ylim(0, 102)
        ax.set_title(domain)
        ax.grid(alpha=0.3)
    axes[0][-1].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    tmp.replace(path)
    plt.close(fig)


def main(args: Args) -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    if not args.plot_only:
        for name in args.domains:
            domain = make_domain(name)
            for seed in range(args.seeds):
                full = Dataset.generate(domain, seed)
                for walks in args.walks:
                    data = subset(full, domain, walks, seed)
                    for method in args.methods:
                        path = _path(name, method, walks, seed)
                        if path.exists() and not args.force:
                            continue
                        t0 = time.perf_counter()
                        curves = (method == "cigan" and from_imagined_benchmark(name, data, full, seed)
                                  or run_cell(domain, method, data, seed))
                        write_json(path, {"domain": name, "method": method, "walks": walks, "seed": seed,
                                          "curves": curves, "wall_time_s": time.perf_counter() - t0})
                        print(f"{name} {method} walks={walks} seed={seed}: "
                              + ", ".join(f"{c} {100 * v['test']:.1f}%" for c, v in curves.items())
                              + f" [{time.perf_counter() - t0:.0f} s]", flush=True)
    table = collect()
    write_atomic(RESULTS.parent / "data_budget.md", markdown(table).encode())
    plot(table, RESULTS.parent / "data_budget.png")
    print(markdown(table))


if __name__ == "__main__":
    main(tyro.cli(Args))
