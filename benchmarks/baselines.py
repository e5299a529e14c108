"""Baselines and trivial references on every domain: the table the README shows.

    python benchmarks/baselines.py --seeds 5

Runs `cigan.evaluation.evaluate` (k chosen on dev, every seed scored on test) for K-means, temporal K-means,
spectral clustering and the three trivial references on the paper's three domains and the shipped mazes,
writes one JSON per run to results/, and writes results/baselines.md with the paper's numbers beside ours.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import tyro

from cigan.domains import PAPER_DOMAINS, make_domain
from cigan.evaluation import BASELINES, REFERENCES, evaluate
from cigan.io import write_atomic, write_json

MAZES = ("maze:serpentine", "maze:four-rooms", "maze:spiral")
# Paper Table 1, and the test-set values from the comments in its source (the table's door-key baseline
# columns are dev-set numbers; see shared/notes/paper-facts.md).
PAPER_TABLE = {"kmeans": ("12.25%", "100%", "0.0%"), "temporal-kmeans": ("7.0%", "100%", "0.0%"),
               "spectral": ("8.75%", "60%", "20.0%")}
PAPER_TEST = {"kmeans": ("12.25%", "56.58%", "24.50%"), "temporal-kmeans": ("7.00%", "56.58%", "17.50%"),
              "spectral": ("8.75%", "56.58%", "31.50%")}


@dataclass
class Args:
    seeds: int = 5
    """Training seeds per baseline."""
    out: Path = Path(__file__).parent / "results"
    """Folder for the JSON results and baselines.md."""
    mazes: bool = True
    """Also run the shipped mazes."""
    table_only: bool = False
    """Rebuild baselines.md from the JSON files already in --out, without running anything."""


def cell(r: dict) -> str:
    seeds = " ".join(f"{100 * e['feasibility']:.1f}" for e in r["seeds"])
    k = f", k={r['selected']['n_clusters']}" if "n_clusters" in r["selected"] else ""
    spread = f" ± {100 * r['feasibility_std']:.1f}" if r["n_seeds"] > 1 else ""
    per_seed = f" ({seeds})" if r["n_seeds"] > 1 else ""
    return f"{100 * r['feasibility_mean']:.1f}%{spread}{k}{per_seed}"


def main(args: Args) -> None:
    args.out.mkdir(parents=True, exist_ok=True)
    domains = list(PAPER_DOMAINS) + (list(MAZES) if args.mazes else [])
    results: dict[tuple[str, str], dict] = {}
    for name in domains:
        for method in REFERENCES + BASELINES if args.table_only else ():
            results[name, method] = json.loads((args.out / f"{name.replace(':', '-')}_{method}.json").read_text())
        domain = None if args.table_only else make_domain(name)
        for method in () if args.table_only else REFERENCES + BASELINES:
            t0 = time.perf_counter()
            # the README's cells: Causal InfoGAN in the data protocol, baselines by their centroids (imagined)
            r = evaluate(domain, method, args.seeds,
                         protocol="data" if method in ("cigan", "cigan-paper", "infogan") else "imagined")
            dt = time.perf_counter() - t0
            r["wall_time_s"] = dt
            results[name, method] = r
            write_json(args.out / f"{name.replace(':', '-')}_{method}.json", r)
            print(f"{name:20s} {method:20s} {cell(r)}  [{dt:.1f} s]", flush=True)

    lines = [f"Test feasibility, mean ± std over {args.seeds} seeds (per-seed values in brackets), k chosen on dev "
             f"from {{8, …, 256}}. Made by `python benchmarks/baselines.py --seeds {args.seeds}`.", "",
             "| method | " + " | ".join(domains) + " |", "|---" * (len(domains) + 1) + "|"]
    for method in REFERENCES + BASELINES:
        lines.append(f"| {method} | " + " | ".join(cell(results[d, method]) for d in domains) + " |")
    lines.append("| share of unreachable test pairs | " + " | ".join(
        f"{100 * results[d, 'no-plan']['seeds'][0]['n_unreachable'] / results[d, 'no-plan']['seeds'][0]['n_pairs']:.1f}%"
        for d in domains) + " |")
    lines += ["", "The paper (Table 1; its door-key baseline columns are dev-set numbers) and the test-set values "
              "from its source:", "", "| method | tunnels | door-key | rescaled door-key |", "|---|---|---|---|"]
    for m in BASELINES:
        lines.append(f"| {m} (Table 1) | " + " | ".join(PAPER_TABLE[m]) + " |")
        lines.append(f"| {m} (test, from the source) | " + " | ".join(PAPER_TEST[m]) + " |")
    baseline_time = sum(results[d, m]["wall_time_s"] for d in PAPER_DOMAINS for m in BASELINES)
    lines += ["", f"Wall time of the three baselines on the three paper domains ({args.seeds} seeds, "
              f"6 values of k each, fit + dev + test): {baseline_time:.0f} s."]
    write_atomic(args.out / "baselines.md", ("\n".join(lines) + "\n").encode())
    print("\n".join(lines))


if __name__ == "__main__":
    main(tyro.cli(Args))
