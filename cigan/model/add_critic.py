"""Add a reachability critic to a saved 2D checkpoint, so that it can plan in the imagined protocol.

    python -m cigan.model.add_critic CHECKPOINT_DIR [--iterations 1500]

The critic is trained on the walks of the checkpoint's own data seed; G, Q, T and the planning tables are kept,
so the data protocol plans exactly as before. The folder is rewritten by `CausalInfoGAN.save`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import tyro

from cigan.causal_infogan import CausalInfoGAN
from cigan.data import Dataset
from cigan.domains import make_domain
from cigan.model.train import attach_critic


@dataclass
class Args:
    checkpoint: tyro.conf.Positional[Path]
    iterations: int = 1500


def main(args: Args) -> None:
    info = json.loads((args.checkpoint / "config.json").read_text())
    domain = make_domain(info["domain"])
    model = CausalInfoGAN.load(args.checkpoint, domain)
    attach_critic(model.model_, Dataset.generate(domain, model.model_.config.seed), args.iterations)
    model.save(args.checkpoint)
    print(f"added a critic ({args.iterations} iterations) to {args.checkpoint}")


if __name__ == "__main__":
    main(tyro.cli(Args))
