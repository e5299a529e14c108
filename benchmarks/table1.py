"""Table 1 of the paper, reproduced in blocks by planning protocol: every method × the three paper domains × 5
seeds on the fixed test sets.

    python benchmarks/table1.py --seeds 5                       # runs what is missing, then writes the table
    python benchmarks/table1.py --domains tunnels --methods cigan   # one cell (e.g. two processes, one per core)
    python benchmarks/table1.py --table-only                    # rebuild results/table1.md from the JSON files
    python benchmarks/table1.py --workers 2                     # the fits on two local Ray workers
    python benchmarks/table1.py --ray HEAD:6379                 # ... or on a Ray cluster

Blocks (`cigan.protocols`):
  * imagined — the paper's claim, nothing but trained networks at plan time. Causal InfoGAN's row is read from
    `benchmarks/imagined.py`'s per-seed files (results/imagined/, the same trained models scored in both
    protocols; this script does not train them again); the clustering baselines' rows are their centroid plans.
  * data-assisted — may use the training data: Causal InfoGAN's data graph + routes, the no-learning replay graph
    (the bar a data-assisted method must clear), and every clustering baseline with the same routes decoder.
  * trivial references.
Each other cell is one `cigan.evaluation.evaluate` run (hyper-parameters chosen on dev, every seed scored on
test), stored as results/DOMAIN_METHOD.json (data-assisted baselines: DOMAIN_METHOD_data.json) — the files
`benchmarks/baselines.py` writes for the centroid rows, so those are not rerun when their JSON already holds
enough seeds (`--force` reruns). The table gives every seed, the training time of each run (fit time, one CPU
thread), and the paper's numbers beside ours.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tyro

from cigan.domains import PAPER_DOMAINS, make_domain
from cigan.evaluation import evaluate
from cigan.io import write_atomic, write_json

RESULTS = Path(__file__).parent / "results"
METHOD_NAMES = {"cigan": "Causal InfoGAN (ours: defaults)", "cigan-paper": "Causal InfoGAN, the paper's recipe",
                "infogan": "InfoGAN (same loop and planner, no T)", "kmeans": "K-means",
                "temporal-kmeans": "temporal K-means", "spectral": "spectral clustering",
                "replay-graph": "replay graph (no learning)",
                "reachable-straight": "reference: reachable-straight", "no-plan": "reference: always no plan"}
BASELINES = ("kmeans", "temporal-kmeans", "spectral")
# (block title, [(method, protocol, row label)]); protocol "imagined-benchmark": read from results/imagined/
BLOCKS = [
    ("Imagined protocol (the paper's claim: the trained networks alone plan)", [
        ("cigan", "imagined-benchmark", "Causal InfoGAN: hallucinated graph + critic"),
        ("kmeans", "imagined", "K-means: centroid plans"),
        ("temporal-kmeans", "imagined", "temporal K-means: centroid plans"),
        ("spectral", "imagined", "spectral clustering: centroid plans")]),
    ("Data-assisted protocol (plans may use the training walks)", [
        ("cigan", "data", "Causal InfoGAN (ours: defaults): data graph + routes"),
        ("cigan-paper", "data", "Causal InfoGAN, the paper's recipe"),
        ("infogan", "data", "InfoGAN (same loop and planner, no T)"),
        ("replay-graph", "data", "replay graph (no learning: Dijkstra over every training observation)"),
        ("kmeans", "data", "K-means + routes"),
        ("temporal-kmeans", "data", "temporal K-means + routes"),
        ("spectral", "data", "spectral clustering + routes")]),
    ("Trivial references", [
        ("reachable-straight", "imagined", "reachable-straight"),
        ("no-plan", "imagined", "always no plan")]),
]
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
    workers: int | None = None
    """Run each cell's (seed × candidate) fits on this many local Ray workers (pip install -e ".[ray]")."""
    ray: str | None = None
    """Run them on the Ray cluster at this address (HOST:PORT) instead."""


def _protocol(method: str, data_block: bool) -> str:
    """The protocol of a run: Causal InfoGAN's rows and the replay graph are data-assisted; a baseline is
    data-assisted in the data block (routes) and imagined (centroids) otherwise."""
    if method in ("cigan", "cigan-paper", "infogan", "replay-graph"):
        return "data"
    return "data" if data_block else "imagined"


def _path(out: Path, domain: str, method: str, protocol: str = "imagined") -> Path:
    suffix = "_data" if protocol == "data" and method in BASELINES else ""
    return out / f"{domain.replace(':', '-')}_{method}{suffix}.json"


def _imagined_benchmark(out: Path, domain: str) -> dict | None:
    """Causal InfoGAN's imagined test scores from benchmarks/imagined.py, in evaluate()'s shape (no dev choice:
    the defaults, one model per seed)."""
    runs = sorted((json.loads(p.read_text()) for p in (out / "imagined").glob(f"{domain.replace(':', '-')}_seed*.json")),
                  key=lambda r: r["seed"])
    if not runs:
        return None
    f = [r["planners"]["imagined"]["test"]["feasibility"] for r in runs]
    return {"method": "cigan", "n_seeds": len(runs), "feasibility_mean": float(np.mean(f)),
            "feasibility_std": float(np.std(f)), "selected": {},
            "seeds": [{"feasibility": x, "fit_time_s": r["fit_time_s"]} for x, r in zip(f, runs)]}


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
            protocols = ["data", "imagined"] if method in BASELINES else [_protocol(method, False)]
            for protocol in protocols:
                path = _path(args.out, name, method, protocol)
                if path.exists() and not args.force:
                    old = json.loads(path.read_text())
                    if old["n_seeds"] >= args.seeds or old["method"] in ("no-plan", "reachable-straight", "straight"):
                        print(f"{name:20s} {method:20s} {protocol:8s} kept {path.name}", flush=True)
                        continue
                t0 = time.perf_counter()
                r = evaluate(domain, method, args.seeds, protocol=protocol, workers=args.workers, ray_address=args.ray)
                r["wall_time_s"] = time.perf_counter() - t0
                write_json(path, r)
                print(f"{name:20s} {method:20s} {protocol:8s} {_cell(r)}  train {_time(r)}  [{r['wall_time_s']:.0f} s]",
                      flush=True)


def table(out: Path, seeds: int) -> str:
    domains = list(PAPER_DOMAINS)
    lines = [f"Test feasibility (share of the 400 fixed test pairs planned feasibly, by the exact oracle), mean ± std "
             f"over the seeds run (every seed in brackets; {seeds} asked); hyper-parameters chosen on dev. Training "
             "time per run is the fit time of one model on one CPU thread (the clustering baselines: one k). Made "
             f"by `python benchmarks/table1.py --seeds {seeds}`; Causal InfoGAN's imagined row by "
             "`python benchmarks/imagined.py`.", "",
             "| method | " + " | ".join(domains) + " | train time per run |", "|---" * (len(domains) + 2) + "|"]
    for title, rows in BLOCKS:
        lines.append(f"| **{title}** |" + " |" * (len(domains) + 1))
        for method, protocol, label in rows:
            if protocol == "imagined-benchmark":
                rs = [_imagined_benchmark(out, d) for d in domains]
            else:
                rs = [json.loads(p.read_text()) if (p := _path(out, d, method, protocol)).exists() else None
                      for d in domains]
            times = " / ".join(_time(r) for r in rs)
            lines.append(f"| {label} | " + " | ".join(_cell(r) for r in rs) + f" | {times} |")
            if method in PAPER and protocol == ("imagined-benchmark" if method == "cigan" else "imagined"):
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
