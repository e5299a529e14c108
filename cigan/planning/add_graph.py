"""Build the imagined protocol's hallucinated graph of a saved 2D checkpoint and store it in the checkpoint, so
that a load plans at once instead of rebuilding it (a minute or two on 2 CPU cores; `HallucinatedGraph`), with
the margin check of every edge made (`HallucinatedGraph.check_margins`, another 2-3 minutes), so that a click
searches the graph once instead of checking each candidate path's hops.

    python -m cigan.planning.add_graph CHECKPOINT_DIR

The graph is made by the trained networks alone (G's samples, the critic's verdicts), so the checkpoint still
holds no training data for the imagined protocol. The folder is rewritten by `CausalInfoGAN.save`; a later
change of the networks (`cigan.model.add_critic`) drops the stored graph.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import tyro

from cigan.causal_infogan import CausalInfoGAN
from cigan.domains import make_domain
from cigan.errors import CiganError


@dataclass
class Args:
    checkpoint: tyro.conf.Positional[Path]


def add_graph(checkpoint: Path) -> float:
    """Build and store the graph; returns the build's seconds."""
    config = checkpoint / "config.json"
    if not config.is_file():
        raise CiganError(f"{str(checkpoint)!r} is not a checkpoint folder (no {config.name})")
    model = CausalInfoGAN.load(checkpoint, make_domain(json.loads(config.read_text())["domain"]))
    t0 = time.perf_counter()
    model.hallucinated().check_margins()  # every edge's margin check too: a click then searches once
    seconds = time.perf_counter() - t0
    model.save(checkpoint)
    return seconds


def main(args: Args) -> None:
    try:
        seconds = add_graph(args.checkpoint)
    except CiganError as e:
        raise SystemExit(f"error: {e}") from None
    print(f"stored the hallucinated graph of {args.checkpoint} (built in {seconds:.0f} s)")


if __name__ == "__main__":
    main(tyro.cli(Args))
