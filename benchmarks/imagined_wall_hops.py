"""Which hops of the imagined planner cross a wall, on dev: the diagnostic behind the README's tunnels seed 4.

    python benchmarks/imagined_wall_hops.py --checkpoint DIR --domain tunnels

Loads a checkpoint trained with the imagined protocol's parts, plans the dev pairs through its hallucinated
graph, and lists the wall-crossing hops of the infeasible plans (end points, whether each end lies in free space,
the critic's score C of the hop against the acceptance threshold), most frequent first, with the number of
generated nodes inside walls.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tyro

from cigan.causal_infogan import CausalInfoGAN
from cigan.domains import make_domain
from cigan.evaluation.metrics import score
from cigan.evaluation.pairs import evaluation_set
from cigan.geometry import segments_hit_rects


@dataclass
class Args:
    checkpoint: Path
    domain: str = "tunnels"
    top: int = 8


def main(args: Args) -> None:
    domain = make_domain(args.domain)
    model = CausalInfoGAN.load(args.checkpoint, domain, protocol="imagined")
    dev = evaluation_set(domain, "dev")
    plans = model.plan_observations(dev.starts, dev.goals)
    metrics, verdicts = score(domain, dev, plans)
    nodes = model.hallucinated().nodes
    print(f"dev feasibility {100 * metrics['feasibility']:.2f}%; {len(nodes)} nodes, "
          f"{int((~domain.is_free(nodes)).sum())} of them inside a wall")
    hops = Counter()
    for plan, verdict in zip(plans, verdicts):
        if plan is None or verdict.feasible:
            continue
        a, b = plan[:-1], plan[1:]
        hit = segments_hit_rects(a[:, :2], b[:, :2], domain.wall_rects)
        for i in np.flatnonzero(hit.any(1) if hit.ndim == 2 else hit):
            ends = tuple(tuple(np.round(p[:2], 3).tolist()) for p in (a[i], b[i]))
            free = tuple(bool(x) for x in domain.is_free(np.stack([a[i], b[i]])))
            hops[(ends, free)] += 1
    print(f"{sum(hops.values())} wall-crossing hops in the infeasible plans; most frequent:")
    graph = model.hallucinated()
    for ((p, q), (fp, fq)), n in hops.most_common(args.top):
        a, b = (np.array([list(x) + [0.0] * (nodes.shape[1] - 2)]) for x in (p, q))
        c = float(graph.critic.probability(a, b, spacing=graph.config.spacing)[0])
        print(f"  {n:4d}  {p} ({'free' if fp else 'in a wall'}) -> {q} ({'free' if fq else 'in a wall'})  "
              f"C = {c:.2f} (threshold {graph.config.threshold})")


if __name__ == "__main__":
    main(tyro.cli(Args))
