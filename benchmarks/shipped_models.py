"""The shipped 2D checkpoints (assets/models), scored as the explorer plans with them: each protocol on the fixed
dev and test pairs.

    python benchmarks/shipped_models.py                  # results/shipped_models.json and .md
    python benchmarks/shipped_models.py --table-only

The explorer's default planner should be one that plans well on the model a user first sees; this is the number
that says whether it does (the 5-seed numbers of the same recipe are benchmarks/imagined.py's). A checkpoint with
no reachability critic is listed as such under the imagined protocol (`python -m cigan.model.add_critic DIR`).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import tyro

from cigan.causal_infogan import CausalInfoGAN
from cigan.domains import ASSETS, make_domain, shipped_domains, shipped_model
from cigan.errors import CiganError
from cigan.io import write_atomic, write_json
from cigan.names import PROTOCOLS

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling benchmark's per-split scoring
from imagined import score_splits  # noqa: E402


RESULTS = Path(__file__).parent / "results" / "shipped_models.json"
MODELS = {d: shipped_model(d).name for d in shipped_domains()}
"""The shipped checkpoints' folder names (under `Args.models`), by domain."""


@dataclass
class Args:
    domains: list[str] = field(default_factory=lambda: list(MODELS))
    protocols: list[str] = field(default_factory=lambda: list(PROTOCOLS))
    models: Path = ASSETS / "models"
    """Folder of the checkpoints (named as in MODELS)."""
    table_only: bool = False


def run_one(domain_name: str, folder: Path, protocol: str) -> dict:
    domain = make_domain(domain_name)
    try:
        model = CausalInfoGAN.load(folder, domain, protocol=protocol)
    except CiganError as e:
        return {"error": str(e)}
    return score_splits(domain, model)


def table(results: dict) -> str:
    lines = ["| shipped model | protocol | test feasibility | dev feasibility | length ratio (test) | "
             "plan time dev / test (dev: with the graph build) |", "|---|---|---|---|---|---|"]
    for domain, by in results.items():
        for protocol, e in by.items():
            if "error" in e:
                lines.append(f"| {MODELS[domain]} | {protocol} | - | - | - | {e['error'].split(':')[-1].strip()} |")
                continue
            t, d = e["test"], e["dev"]
            lines.append(f"| {MODELS[domain]} | {protocol} | {100 * t['feasibility']:.1f}% | "
                         f"{100 * d['feasibility']:.1f}% | {t['path_length_ratio']:.2f} | "
                         f"{d['plan_time_s']:.0f} s / {t['plan_time_s']:.0f} s |")
    return "\n".join(lines) + "\n"


def main(args: Args) -> None:
    results = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    if not args.table_only:
        unknown = [d for d in args.domains if d not in MODELS]
        if unknown:
            raise CiganError(f"--domains: no shipped model for {unknown}; expected some of {list(MODELS)}")
        if not args.models.is_dir():
            raise CiganError(f"--models: {str(args.models)!r} is not a folder of checkpoints")
        for domain in args.domains:
            for protocol in args.protocols:
                results.setdefault(domain, {})[protocol] = run_one(domain, args.models / MODELS[domain], protocol)
                print(domain, protocol, json.dumps(results[domain][protocol])[:300], flush=True)
            write_json(RESULTS, results)
    text = table(results)
    write_atomic(RESULTS.with_suffix(".md"), text.encode())
    print(text)


if __name__ == "__main__":
    try:
        main(tyro.cli(Args))
    except CiganError as e:
        sys.exit(f"error: {e}")
