"""Choose the shipped 2D checkpoints (assets/models) among the imagined benchmark's saved models, on dev.

    python benchmarks/imagined.py --domains D --seeds 5 --save DIR     # trains and saves {domain}-seed{N}
    python benchmarks/ship_models.py --checkpoints DIR                  # picks, stores the graph, replaces

For each domain, of the seeds saved in DIR, the one whose WORSE dev feasibility of the two protocols (imagined,
data; results/imagined/{domain}_seed{N}.json) is highest, ties broken by the imagined one: the explorer shows
both protocols, so the shipped model should plan well in both. Test pairs play no part. The chosen folder is
copied, given its hallucinated graph (`python -m cigan.planning.add_graph`, so the explorer plans at once) and
put in place of the old one only when complete; the choice is written to assets/models/shipped.json, and the
explorer's saved views of the new models to assets/views (`python -m explorer.saved_views`).
"""

from __future__ import annotations

import json
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path

import tyro

from cigan.domains import ASSETS
from cigan.errors import CiganError
from cigan.io import write_json
from cigan.names import PROTOCOLS
from cigan.planning.add_graph import add_graph

sys.path.insert(0, str(Path(__file__).resolve().parent))
from shipped_models import MODELS  # noqa: E402

RESULTS = Path(__file__).parent / "results" / "imagined"


@dataclass
class Args:
    checkpoints: Path
    """Folder of the imagined benchmark's saved models ({domain}-seed{N}, `benchmarks/imagined.py --save`)."""
    domains: list[str] = field(default_factory=lambda: list(MODELS))
    out: Path = ASSETS / "models"


def choose(domain: str, checkpoints: Path) -> dict:
    """The seed to ship and its dev (and, for the record, test) feasibility in both protocols."""
    name = domain.replace(":", "-")
    rows = []
    for folder in sorted(checkpoints.glob(f"{name}-seed*")):
        seed = int(folder.name.rsplit("seed", 1)[1])
        result = RESULTS / f"{name}_seed{seed}.json"
        if not result.is_file():
            raise CiganError(f"{str(folder)!r} has no benchmark result {str(result)!r} to choose it by")
        p = json.loads(result.read_text())["planners"]
        dev = {k: p[k]["dev"]["feasibility"] for k in PROTOCOLS}
        rows.append({"seed": seed, "folder": str(folder), "dev": dev,
                     "test": {k: p[k]["test"]["feasibility"] for k in PROTOCOLS}})
    if not rows:
        raise CiganError(f"--checkpoints {str(checkpoints)!r} holds no {name}-seed* folder")
    best = max(rows, key=lambda r: (min(r["dev"].values()), r["dev"]["imagined"]))
    return {**best, "seeds_saved": [r["seed"] for r in rows]}


def ship(domain: str, choice: dict, out: Path) -> float:
    target = out / MODELS[domain]
    new, old = target.with_name(target.name + ".new"), target.with_name(target.name + ".old")
    shutil.rmtree(new, ignore_errors=True)
    shutil.copytree(choice["folder"], new)
    seconds = add_graph(new)
    if target.exists():
        target.rename(old)
    new.rename(target)
    shutil.rmtree(old, ignore_errors=True)
    return seconds


def main(args: Args) -> None:
    unknown = [d for d in args.domains if d not in MODELS]
    if unknown:
        raise CiganError(f"--domains: no shipped model for {unknown}; expected some of {list(MODELS)}")
    if not args.checkpoints.is_dir():
        raise CiganError(f"--checkpoints: {str(args.checkpoints)!r} is not a folder")
    choices = {domain: choose(domain, args.checkpoints) for domain in args.domains}  # every error before any copy
    record_path = args.out / "shipped.json"
    record = json.loads(record_path.read_text()) if record_path.is_file() else {}
    for domain, choice in choices.items():
        choice["graph_build_s"] = ship(domain, choice, args.out)
        record[domain] = {k: v for k, v in choice.items() if k != "folder"}
        write_json(record_path, record)
        print(f"{domain}: seed {choice['seed']} of {choice['seeds_saved']}, dev imagined "
              f"{100 * choice['dev']['imagined']:.1f}% / data {100 * choice['dev']['data']:.1f}% "
              f"(graph {choice['graph_build_s']:.0f} s)", flush=True)
    if args.out == ASSETS / "models":  # the explorer draws the shipped models' maps from their saved views
        from explorer import saved_views

        saved_views.main(domains=list(args.domains))


if __name__ == "__main__":
    try:
        main(tyro.cli(Args))
    except CiganError as e:
        sys.exit(f"error: {e}")
