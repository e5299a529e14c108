"""Make a saved 2D checkpoint able to plan in the imagined protocol: the coverage phase on G, then a critic.

    python -m cigan.model.add_critic CHECKPOINT_DIR [--iterations 1500] [--coverage-iterations 400]

Both are trained on the checkpoint's own data seed (`cigan.model.train.attach_imagination`); Q, T and the planning
tables are kept, so the data protocol plans exactly as before (G changes: the "edges" and "generator" decoders'
waypoints do). The folder is rewritten by `CausalInfoGAN.save`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import tyro

from cigan.causal_infogan import CausalInfoGAN
from cigan.data import Dataset
from cigan.domains import make_domain
from cigan.model.train import attach_imagination


@dataclass
class Args:
    checkpoint: tyro.conf.Positional[Path]
    iterations: int = 1500
    features: int = 128
    """Fourier features of the critic (TrainConfig.critic_features)."""
    coverage_iterations: int = 400
    """Steps of the coverage phase on G (TrainConfig.coverage_iterations; 0 keeps G)."""


def main(args: Args) -> None:
    info = json.loads((args.checkpoint / "config.json").read_text())
    domain = make_domain(info["domain"])
    model = CausalInfoGAN.load(args.checkpoint, domain)
    attach_imagination(model.model_, Dataset.generate(domain, model.model_.config.seed),
                       critic_iterations=args.iterations, coverage_iterations=args.coverage_iterations,
                       features=args.features)
    model.save(args.checkpoint)
    print(f"added the coverage phase ({args.coverage_iterations} steps) and a critic ({args.iterations} "
          f"iterations) to {args.checkpoint}")


if __name__ == "__main__":
    main(tyro.cli(Args))
