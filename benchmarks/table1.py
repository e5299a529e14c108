"""Table 1 of the paper, reproduced: every method × the three paper domains × 5 seeds on the fixed test sets.

    python benchmarks/table1.py --seeds 5                       # runs what is missing, then writes the table
    python benchmarks/table1.py --domains tunnels --methods cigan   # one cell (e.g. two processes, one per core)
    python benchmarks/table1.py --table-only                    # rebuild results/table1.md from the JSON files

Each (domain, method) is one `cigan.evaluation.evaluate` run (hyper-parameters chosen on dev, every seed scored on
test), stored as results/DOMAIN_METHOD.json — the same files `benchmarks/baselines.py` writes, so the clustering
baselines are not rerun when their JSON already holds enough seeds (`--force` reruns). The table gives every
seed, the training time of each run (fit time, one CPU thread), and the paper's numbers beside ours.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import tyro

from cigan.domains import PAPER_DOMAINS, make_domain
from cigan.evaluation import evaluate
from cigan.io import write_atomic, write_json

RESULTS = Path(__file__).parent / "results"
METHOD_NAMES = {"cigan": "Causal InfoGAN (ours: defaults)", "cigan-paper": "Causal InfoGAN, the paper's recipe",
                "infogan": "InfoGAN (same loop and planner, no T)", "kmeans": "K-means",
                "temporal-kmeans": "temporal K-means", "spectral": "spectral clustering",
                "reachable-straight": "reference: reachable-straight", "no-plan": "reference: always no plan"}
# Table 1 of the paper; the door-key baseline columns there are dev-set numbers, their test values (from the
# paper's source, shared/notes/paper-facts.md) in brackets.
PAPER = {"cigan": ("98%", "98%", "97%"), "kmeans": ("12.25%", "100% [56.58%]", "0.0% [24.50%]"),
         "temporal-kmeans": ("7.0%", "100% [56.58%]", "0.0% [17.50%]"),
         "spectral": ("8.75%", "60% [56.58%]", "20.0% [31.50%]")}


@dataclass
class Args:
    seeds: int = 5
    """Training seeds per method (0 .. seeds-1)."""
    domains: list[str] = field(default_factory=lambda: list(PAPER_DOMAINS))
    """Domains to run (the table always shows the three paper domains; mazes: see README)."""
    methods: list[str] = field(default_factory=lambda: list(METHOD_NAMES))
    """Methods to run (see cigan.evaluation.METHODS)."""
    out: Path = RESULTS
    """Folder of the JSON results and table1.md."""
    force: bool = False
    """Rerun a (domain, method) even if its JSON already has enough seeds."""
    table_only: bool = False
    """Only rebuild table1.md from the JSON files in --out."""


def _path(out: Path, domain: str, method: str) -> Path:
    return out / f"{domain.replace(':', '-')}_{method}.json"


def _cell(r: dict | None) -> str:
    if r is None:
        return "not run"
    pct = [f"{100 * e['feasibility']:.1f}" for e in r["seeds"]]
    spread = f" ± {100 * r['feasibility_std']:.1f}" if r["n_seeds"] > 1 else ""
    k = f", k={r['selected']['n_clusters']}" if "n_clusters" in r["selected"] else ""
    return f"**{100 * r['feasibility_mean']:.1f}%**{spread}{k} ({' '.join(pct)})" if r["n_seeds"] > 1 else \
        f"{100 * r['feasibility_mean']:.1f}%"


def _time(r: dict | None) -> str:
    if r is None or r["method"] in ("no-plan", "reachable-straight"):
        return "-"
    t = [e["fit_time_s"] for e in r["seeds"]]
    return f"{min(t):.0f}–{max(t):.0f} s" if len(r["selected"]) == 0 else f"{min(t):.1f}–{max(t):.1f} s"


def run(args: Args) -> None:
    for name in args.domains:
        domain = make_domain(name)
        for method in args.methods:
            path = _path(args.out, name, method)
            if path.exists() and not args.force:
                old = json.loads(path.read_text())
                if old["n_seeds"] >= args.seeds or old["method"] in ("no-plan", "reachable-straight", "straight"):
                    print(f"{name:20s} {method:20s} kept {path.name}", flush=True)
                    continue
            t0 = time.perf_counter()
            # the README's cells: Causal InfoGAN in the data protocol, baselines by their centroids (imagined)
            r = evaluate(domain, method, args.seeds,
                         protocol="data" if method in ("cigan", "cigan-paper", "infogan") else "imagined")
            r["wall_time_s"] = time.perf_counter() - t0
            write_json(path, r)
            print(f"{name:20s} {method:20s} {_cell(r)}  train {_time(r)}  [{r['wall_time_s']:.0f} s]", flush=True)


def table(out: Path, seeds: int) -> str:
    domains = list(PAPER_DOMAINS)
    lines = [f"Test feasibility (share of the 400 fixed test pairs planned feasibly, by the exact oracle), mean ± std "
             f"over {seeds} seeds, every seed in brackets; hyper-parameters chosen on dev. Training time per run is "
             "the fit time of one model on one CPU thread (the clustering baselines: one k). Made by "
             f"`python benchmarks/table1.py --seeds {seeds}`.", "",
             "| method | " + " | ".join(domains) + " | train time per run |", "|---" * (len(domains) + 2) + "|"]
    for method, label in METHOD_NAMES.items():
        rs = [json.loads(p.read_text()) if (p := _path(out, d, method)).exists() else None for d in domains]
        times = " / ".join(_time(r) for r in rs)
        lines.append(f"| {label} | " + " | ".join(_cell(r) for r in rs) + f" | {times} |")
        if method in PAPER:
            lines.append(f"| ↳ paper | " + " | ".join(PAPER[method]) + " | - |")
    return "\n".join(lines) + "\n"


def main(args: Args) -> None:
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.table_only:
        run(args)
    text = table(args.out, args.seeds)
    write_atomic(args.out / "table1.md", text.encode())
    print(text)


if __name__ == "__main__":
    main(tyro.cli(Args))
