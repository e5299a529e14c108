"""Why the imagined protocol fails with few walks: the hallucinated graph and the critic of one model.

    python benchmarks/imagined_low_data.py --domain tunnels --walks 100 --seed 0 --save DIR   # trains, saves
    python benchmarks/imagined_low_data.py --domain tunnels --checkpoint DIR                  # an earlier model

Causal InfoGAN (the imagined benchmark's recipe) on the first `walks` walks of the seed's data (as
benchmarks/data_budget.py trains it), then, on the fixed test pairs: feasibility and reach rate; the graph's
nodes without any accepted hop and its strongly connected components; how many test starts and goals link to a
node; and the critic's score on short moves between free points (steps N(0, 0.03²) from uniform free starts,
those the oracle finds feasible) — the hops the planner needs it to accept (threshold `ImaginedConfig.threshold`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tyro
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from cigan.causal_infogan import CausalInfoGAN
from cigan.data import Dataset
from cigan.domains import make_domain
from cigan.evaluation.metrics import score
from cigan.evaluation.pairs import evaluation_set


@dataclass
class Args:
    domain: str = "tunnels"
    walks: int = 100
    seed: int = 0
    checkpoint: Path | None = None
    """A model saved by an earlier run (--save): no training."""
    save: Path | None = None


def main(args: Args) -> None:
    domain = make_domain(args.domain)
    if args.checkpoint is not None:
        model = CausalInfoGAN.load(args.checkpoint, domain, protocol="imagined")
    else:
        full = Dataset.generate(domain, args.seed)
        data = Dataset.from_trajectories(domain, full.trajectories[:args.walks], args.seed)
        t0 = time.perf_counter()
        model = CausalInfoGAN(domain, seed=args.seed, protocol="imagined", progress=False).fit(data)
        print(f"trained on {args.walks} walks in {time.perf_counter() - t0:.0f} s")
    graph = model.hallucinated()
    if args.save is not None:
        model.save(args.save)  # with its graph
    test = evaluation_set(domain, "test")
    metrics, _ = score(domain, test, model.plan_observations(test.starts, test.goals))
    print(f"test feasibility {100 * metrics['feasibility']:.1f}%, reach rate {100 * metrics['reach_rate']:.1f}%")

    n = len(graph.nodes)
    degree = np.bincount(graph.edges[:, 0], minlength=n)
    adjacency = coo_matrix((np.ones(len(graph.edges)), (graph.edges[:, 0], graph.edges[:, 1])), shape=(n, n))
    _, labels = connected_components(adjacency, directed=True, connection="strong")
    sizes = np.sort(np.bincount(labels))[::-1]
    print(f"graph: {n} nodes, {len(graph.edges)} hops; {int((degree == 0).sum())} nodes with no accepted hop; "
          f"largest components {sizes[:4].tolist()}")
    starts, goals = np.unique(graph.links(test.starts, True)[0]), np.unique(graph.links(test.goals, False)[0])
    print(f"test starts linked to a node: {len(starts)} / {len(test.starts)}, goals: {len(goals)} / {len(test.goals)}")

    rng = np.random.default_rng(0)
    a = domain.sample_starts(2000, rng)
    b = a.copy()
    b[:, :2] += rng.normal(0.0, 0.03, (len(a), 2))
    free = np.array([v.feasible for v in domain.check_plans(a, b, [np.stack(p) for p in zip(a, b)])])
    c = model.model_.critic.probability(a[free], b[free], spacing=graph.config.spacing)
    print(f"critic on {int(free.sum())} short free moves: median C {np.median(c):.3f}, "
          f"share above the threshold {graph.config.threshold:g}: {100 * (c > graph.config.threshold).mean():.1f}%")


if __name__ == "__main__":
    main(tyro.cli(Args))
