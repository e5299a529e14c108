"""What the imagined protocol's parts buy, on dev: one GAN per seed, then variants of the coverage phase and of
the hallucinated graph over it, each scored on the dev pairs (tuning happens here, never on test).

    python benchmarks/imagined_ablation.py --domain tunnels --seeds 2 3 4 --variants base balance1 nodes32k

The GAN (the expensive part) and the critic (it reads only the walks, not G) are trained once per seed and
cached under --cache; each variant deep-copies the GAN's model, runs its coverage phase and builds its graph.
Besides dev feasibility it prints where the nodes are: the share of free space within 0.03 of a node, and
the nodes and components per named start region (the tunnels of the tunnels domain).
"""

from __future__ import annotations

import copy
import hashlib
import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
import tyro
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from cigan.data import Dataset
from cigan.domains import make_domain
from cigan.evaluation.metrics import score
from cigan.evaluation.pairs import evaluation_set
from cigan.geometry import points_in_rects
from cigan.io import write_atomic, write_json
from cigan.model.config import TrainConfig
from cigan.model.coverage import CoverageConfig, fit_coverage
from cigan.model.critic import CriticConfig, fit_critic
from cigan.model.train import train
from cigan.planning.imagined import HallucinatedGraph, ImaginedConfig

DEFAULT_CRITIC = CriticConfig.of(TrainConfig.critic_iterations, TrainConfig.critic_features)
VARIANTS: dict[str, tuple[CoverageConfig, ImaginedConfig] | tuple[CoverageConfig, ImaginedConfig, CriticConfig]] = {
    "defaults": (CoverageConfig(), ImaginedConfig()),
    "base": (CoverageConfig(balance=0.0), ImaginedConfig()),
    "nocoverage": (CoverageConfig(iterations=0), ImaginedConfig()),
    "coverage1200": (CoverageConfig(iterations=1200, balance=0.0), ImaginedConfig()),
    "balance1": (CoverageConfig(balance=1.0), ImaginedConfig()),
    "balance05": (CoverageConfig(balance=0.5), ImaginedConfig()),
    "nodes32k": (CoverageConfig(balance=0.0), ImaginedConfig(n_nodes=32000)),
    "balance1-nodes32k": (CoverageConfig(balance=1.0), ImaginedConfig(n_nodes=32000)),
    "samples8": (CoverageConfig(samples=8, balance=0.0), ImaginedConfig()),
    "uniform-nodes": (CoverageConfig(iterations=0), ImaginedConfig(nodes="uniform")),
    "balance1-critic750": (CoverageConfig(balance=1.0), ImaginedConfig(), replace(DEFAULT_CRITIC, iterations=750)),
    "uniform-critic750": (CoverageConfig(iterations=0), ImaginedConfig(nodes="uniform"),
                          replace(DEFAULT_CRITIC, iterations=750)),
    "balance1-critic-batch512": (CoverageConfig(balance=1.0), ImaginedConfig(), replace(DEFAULT_CRITIC, batch=512)),
}


@dataclass
class Args:
    domain: str = "tunnels"
    seeds: list[int] = field(default_factory=lambda: [2, 3, 4])
    variants: list[str] = field(default_factory=lambda: ["base", "balance1", "nodes32k"])
    cache: Path = Path("/tmp/cigan-ablation")
    out: Path = Path(__file__).parent / "results" / "imagined_ablation"
    table_only: bool = False
    """Only rebuild results/imagined_ablation.md from the JSON files."""


def table(out: Path) -> str:
    """Dev feasibility per variant (rows) and seed (columns), with the nodes in each named region."""
    rows = [json.loads(p.read_text()) for p in sorted(out.glob("*.json"))]
    seeds = sorted({(r["domain"], r["seed"]) for r in rows})
    variants = list(dict.fromkeys(r["variant"] for r in sorted(rows, key=lambda r: list(VARIANTS).index(r["variant"]))))
    by = {(r["domain"], r["seed"], r["variant"]): r for r in rows}
    head = "| variant | " + " | ".join(f"{d} seed {s}" for d, s in seeds) + " |"
    lines = [head, "|---|" + "---|" * len(seeds)]
    for v in variants:
        cells = []
        for d, s in seeds:
            r = by.get((d, s, v))
            if r is None:
                cells.append("-")
                continue
            nodes = ", ".join(f"{x['nodes']}/{x['components']}" for x in r["regions"].values())
            cells.append(f"{100 * r['dev']['feasibility']:.2f}% ({nodes})")
        lines.append(f"| {v} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n\nCells: dev feasibility (nodes / connected components in each named region).\n"


def _gan(domain, data, seed: int, cache: Path):
    path = cache / f"{domain.name.replace(':', '-')}_seed{seed}.pt"
    if path.exists():
        return torch.load(path, weights_only=False)
    t0 = time.perf_counter()
    model = train(domain, data, TrainConfig(seed=seed, critic_iterations=0), progress=False)
    t1 = time.perf_counter()
    critic = fit_critic(data.trajectories, model.obs_scale, DEFAULT_CRITIC, seed=seed)
    times = {"gan_s": t1 - t0, "critic_s": time.perf_counter() - t1}
    cache.mkdir(parents=True, exist_ok=True)
    torch.save((model, critic, times), path)
    return model, critic, times


def _critic(domain, data, model, seed: int, config: CriticConfig, cache: Path):
    """A critic other than the default, cached per seed and config."""
    key = hashlib.sha256(repr(config).encode()).hexdigest()[:10]
    path = cache / f"{domain.name.replace(':', '-')}_seed{seed}_critic{key}.pt"
    if path.exists():
        return torch.load(path, weights_only=False)
    t0 = time.perf_counter()
    critic = fit_critic(data.trajectories, model.obs_scale, config, seed=seed)
    out = (critic, time.perf_counter() - t0)
    torch.save(out, path)
    return out


def _where(domain, graph: HallucinatedGraph) -> dict:
    rng = np.random.default_rng(0)
    probe = domain.sample_starts(4000, rng)
    covered = float(np.mean(cKDTree(graph.nodes[:, :2]).query(probe[:, :2])[0] < 0.03))
    n = len(graph.nodes)
    from scipy.sparse import coo_matrix
    adj = coo_matrix((np.ones(len(graph.edges)), (graph.edges[:, 0], graph.edges[:, 1])), shape=(n, n))
    _, comp = connected_components(adj, directed=False)
    inside = points_in_rects(graph.nodes, np.array([r.rect for r in domain.start_regions]).reshape(-1, 4))
    regions = {r.name: {"nodes": int(inside[:, j].sum()), "components": int(len(np.unique(comp[inside[:, j]])))}
               for j, r in enumerate(domain.start_regions)}
    return {"covered_003": covered, "nodes": n, "edges": int(len(graph.edges)), "regions": regions}


def main(args: Args) -> None:
    args.out.mkdir(parents=True, exist_ok=True)
    if args.table_only:
        write_atomic(args.out.parent / "imagined_ablation.md", table(args.out).encode())
        print(table(args.out))
        return
    domain = make_domain(args.domain)
    dev = evaluation_set(domain, "dev")
    for seed in args.seeds:
        data = Dataset.generate(domain, seed)
        gan, critic, times = _gan(domain, data, seed, args.cache)
        for name in args.variants:
            coverage, imagined, *critic_config = VARIANTS[name]
            model = copy.deepcopy(gan)
            model.critic, critic_s = critic, times["critic_s"]
            if critic_config:
                model.critic, critic_s = _critic(domain, data, gan, seed, critic_config[0], args.cache)
            o = model.to_net(torch.as_tensor(data.o, dtype=torch.float32))
            o_next = model.to_net(torch.as_tensor(data.o_next, dtype=torch.float32))
            t0 = time.perf_counter()
            coverage_s = fit_coverage(model, o, o_next, coverage, seed=seed)
            graph = HallucinatedGraph(model, replace(imagined, seed=seed))
            graph_s = time.perf_counter() - t0 - coverage_s
            metrics, verdicts = score(domain, dev, graph.plan(dev.starts, dev.goals))
            result = {"domain": args.domain, "seed": seed, "variant": name, "dev": metrics,
                      "coverage_s": coverage_s, "graph_s": graph_s, **times, "critic_s": critic_s, **_where(domain, graph)}
            write_json(args.out / f"{args.domain.replace(':', '-')}_seed{seed}_{name}.json", result)
            write_atomic(args.out.parent / "imagined_ablation.md", table(args.out).encode())
            print(json.dumps({k: result[k] for k in ("seed", "variant", "covered_003", "regions", "coverage_s",
                                                     "graph_s")}),
                  f"dev {100 * metrics['feasibility']:.2f}%", flush=True)


if __name__ == "__main__":
    main(tyro.cli(Args))
