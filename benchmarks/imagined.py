"""Planning in imagination, measured: Causal InfoGAN's imagined protocol per seed, beside its controls.

    python benchmarks/imagined.py --domains tunnels door-key --seeds 3      # writes results/imagined/*.json
    python benchmarks/imagined.py --table-only                               # results/imagined.md from the JSON

For each domain and seed: one Causal InfoGAN is trained with the defaults (GAN, then the reachability critic; one
run, no restarts, time counted) and the SAME trained model is scored on the fixed dev and test pairs under
  * imagined: the hallucinated graph — G's samples as nodes, hops accepted by the critic (the protocol's default);
  * imagined, uniform nodes (control): the same critic over uniform random points instead of G's samples — how
    much of the planning the critic does without the generator;
  * imagined, T's graph + G's waypoints (the paper's planner): Dijkstra over T, each edge a generated pair;
  * data: the Q-label data graph + routes through the real walks.
Every seed is kept; failures are counted by the oracle's reason.
"""

from __future__ import annotations

import json
import os
import re
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import tyro

from cigan.causal_infogan import CausalInfoGAN
from cigan.data import Dataset
from cigan.domains import make_domain
from cigan.errors import CiganError
from cigan.evaluation.metrics import score
from cigan.evaluation.pairs import evaluation_set
from cigan.io import write_atomic, write_json
from cigan.planning.imagined import HallucinatedGraph, ImaginedConfig

RESULTS = Path(__file__).parent / "results" / "imagined"
PLANNERS = ("imagined", "imagined-uniform-nodes", "imagined-T-graph", "data")


@dataclass
class Args:
    domains: list[str] = field(default_factory=lambda: ["tunnels", "door-key", "rescaled-door-key"])
    seeds: int = 3
    first_seed: int = 0
    table_only: bool = False
    save: Path | None = None
    """Also save each seed's model as a checkpoint folder under this path ({domain}-seed{N})."""
    time_only: bool = False
    """Only time one training per domain (seed --first-seed, with the defaults and whatever cores the machine
    gives torch) into results/imagined_fit_time.json; the per-seed results are left as they are."""
    checkpoints: Path | None = None
    """Score the models saved there by `--save` instead of training (after a plan-time change to the planner);
    the fit times are kept from the existing JSON."""


def failure_kind(reason: str) -> str:
    """The oracle's reason for an infeasible plan without its numbers and places, to count failures by kind
    (idempotent: a kind is its own kind)."""
    if reason.startswith("segment") and "crosses wall" in reason:
        return "a hop crosses a wall"
    if reason.startswith("no plan"):
        return reason
    return re.sub(r"(segment|hop|waypoint) \d+", r"a \1", reason.split(" at waypoint")[0].split(" (")[0])


def score_splits(domain, planner) -> dict:
    """{"dev": ..., "test": ...}: the planner's metrics on the domain's fixed pairs of each split, with its plan time
    (the first split's includes building the hallucinated graph, once per model) and its failures by kind."""
    entry = {}
    for split in ("dev", "test"):
        pairs = evaluation_set(domain, split)
        t0 = time.perf_counter()
        plans = planner.plan_observations(pairs.starts, pairs.goals)
        plan_time = time.perf_counter() - t0
        metrics, verdicts = score(domain, pairs, plans)
        entry[split] = {**metrics, "plan_time_s": plan_time,
                        "failures": dict(Counter(failure_kind(v.reason) for v in verdicts if not v.feasible))}
    return entry


def run_one(domain_name: str, seed: int, save: Path | None, checkpoints: Path | None = None) -> dict:
    domain = make_domain(domain_name)
    name = domain_name.replace(':', '-')
    if checkpoints is not None:
        previous = RESULTS / f"{name}_seed{seed}.json"
        if not previous.is_file():
            raise CiganError(f"--checkpoints: no earlier result {str(previous)!r} to take the fit time from (run "
                             f"{domain_name} seed {seed} without --checkpoints first)")
        model = CausalInfoGAN.load(checkpoints / f"{name}-seed{seed}", domain, protocol="imagined")
        old = json.loads(previous.read_text())
        fit_time = old["fit_time_s"]
        model.model_.critic.train_time_s = old["critic_train_time_s"]
    else:
        data = Dataset.generate(domain, seed)
        t0 = time.perf_counter()
        model = CausalInfoGAN(domain, seed=seed, protocol="imagined", progress=False).fit(data)
        fit_time = time.perf_counter() - t0
    if save is not None:
        model.save(save / f"{name}-seed{seed}")
    planners = {
        "imagined": model,
        "imagined-uniform-nodes": model.with_options(protocol="imagined"),
        "imagined-T-graph": model.with_options(protocol="imagined", graph="model", decoder="generator"),
        "data": model.with_options(protocol="data"),
    }
    planners["imagined-uniform-nodes"].hallucinated_ = HallucinatedGraph(
        model.model_, ImaginedConfig(seed=seed, nodes="uniform"))
    out = {"domain": domain_name, "seed": seed, "fit_time_s": fit_time,
           "critic_train_time_s": getattr(model.model_.critic, "train_time_s", None), "planners": {}}
    for name, planner in planners.items():
        out["planners"][name] = entry = score_splits(domain, planner)
        print(f"{domain_name} seed {seed} {name}: dev {100 * entry['dev']['feasibility']:.1f}% "
              f"test {100 * entry['test']['feasibility']:.1f}% (reach {entry['test']['reach_rate']}) "
              f"{entry['test']['failures']}", flush=True)
    return out


def table() -> str:
    rows = [json.loads(p.read_text()) for p in sorted(RESULTS.glob("*.json"))]
    by = {}
    for r in rows:
        by.setdefault(r["domain"], []).append(r)
    lines = ["| domain | planner | test feasibility, mean (every seed) | reach rate | unreachable → no plan | "
             "length ratio | dev mean | fit time per seed |", "|---|---|---|---|---|---|---|---|"]
    for domain, runs in by.items():
        runs.sort(key=lambda r: r["seed"])
        for name in PLANNERS:
            test = [r["planners"][name]["test"] for r in runs]
            dev = [r["planners"][name]["dev"]["feasibility"] for r in runs]
            f = [t["feasibility"] for t in test]
            ratio = [t["path_length_ratio"] for t in test if t["path_length_ratio"] is not None]
            reach = [t["reach_rate"] for t in test if t["reach_rate"] is not None]
            unr = [t["unreachable_detected"] for t in test if t["unreachable_detected"] is not None]
            lines.append(
                f"| {domain} | {name} | {100 * np.mean(f):.1f}% ({' '.join(f'{100 * x:.1f}' for x in f)}) | "
                f"{100 * np.mean(reach):.1f}% | {f'{100 * np.mean(unr):.1f}%' if unr else '-'} | "
                f"{np.median(ratio) if ratio else float('nan'):.2f} | {100 * np.mean(dev):.1f}% | "
                f"{np.mean([r['fit_time_s'] for r in runs]):.0f} s |")
    fails = ["", "Test failures of the imagined planner, summed over seeds:", ""]
    for domain, runs in by.items():
        c = Counter()
        for r in runs:
            for reason, count in r["planners"]["imagined"]["test"]["failures"].items():
                c[failure_kind(reason)] += count  # runs made before the numbers were dropped
        fails.append(f"- {domain} ({len(runs)} seeds): " + "; ".join(f"{k}: {v}" for k, v in c.most_common()))
    return "\n".join(lines + fails) + "\n"


def main(args: Args) -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    if args.time_only:
        path = RESULTS.parent / "imagined_fit_time.json"
        times = json.loads(path.read_text()) if path.exists() else {}
        for domain in args.domains:
            dom = make_domain(domain)
            data = Dataset.generate(dom, args.first_seed)
            t0 = time.perf_counter()
            model = CausalInfoGAN(dom, seed=args.first_seed, protocol="imagined", progress=False).fit(data)
            times[domain] = {"seed": args.first_seed, "fit_time_s": time.perf_counter() - t0,
                             "critic_train_time_s": model.model_.critic.train_time_s,
                             "torch_threads": torch.get_num_threads(), "cpus": os.cpu_count(),
                             "load_average_1min_after": os.getloadavg()[0]}
            print(domain, times[domain], flush=True)
        write_json(path, times)
        return
    if not args.table_only:
        for domain in args.domains:
            for seed in range(args.first_seed, args.first_seed + args.seeds):
                result = run_one(domain, seed, args.save, args.checkpoints)
                write_json(RESULTS / f"{domain.replace(':', '-')}_seed{seed}.json", result)
    write_atomic(RESULTS.parent / "imagined.md", table().encode())
    print(table())


if __name__ == "__main__":
    try:
        main(tyro.cli(Args))
    except CiganError as e:
        sys.exit(f"error: {e}")
