"""The imagined planner's plan-time settings, tried on dev over saved models: no retraining.

    python benchmarks/imagined.py --domains door-key --seeds 5 --save /tmp/ck          # the models, once
    python benchmarks/imagined_sweep.py --checkpoints /tmp/ck --domain door-key --seeds 0 3 4 \\
        --variants "" "change_threshold=0.45" "change_margin=0.03"                     # results/imagined_sweep/

Every `ImaginedConfig` field the graph is built and searched with (`cigan.planning.imagined`) is a plan-time
choice, so a setting can be chosen on the dev pairs of models trained once. A variant is a comma-separated list
of FIELD=VALUE overrides of the defaults ("" is the defaults). Dev pairs only: the test pairs are for
`benchmarks/imagined.py`.
"""

from __future__ import annotations

import ast
import json
import sys
import time
from collections import Counter
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np
import tyro

from cigan.causal_infogan import CausalInfoGAN
from cigan.domains import make_domain
from cigan.errors import CiganError
from cigan.evaluation.metrics import score
from cigan.evaluation.pairs import evaluation_set
from cigan.io import write_atomic, write_json
from cigan.planning.imagined import LINK_FIELDS, HallucinatedGraph, ImaginedConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling benchmark scripts
from imagined import failure_kind  # noqa: E402

RESULTS = Path(__file__).parent / "results" / "imagined_sweep"


@dataclass
class Args:
    checkpoints: Path
    """Folder of `benchmarks/imagined.py --save` checkpoints ({domain}-seed{N})."""
    domain: str = "door-key"
    seeds: list[int] = field(default_factory=lambda: [0])
    variants: list[str] = field(default_factory=lambda: [""])


def parse_variant(text: str) -> dict:
    """"a=1,b=0.5" → {"a": 1, "b": 0.5}, each name an ImaginedConfig field."""
    names = {f.name for f in fields(ImaginedConfig)}
    out = {}
    for item in filter(None, (t.strip() for t in text.split(","))):
        key, sep, value = item.partition("=")
        if not sep or key not in names:
            raise CiganError(f"variant {text!r}: expected FIELD=VALUE with FIELD one of {sorted(names)}, got {item!r}")
        try:
            out[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            raise CiganError(f"variant {text!r}: {key} expects a Python literal (a number, True, None, a quoted "
                             f"string), got {value!r}") from None
    return out


def main(args: Args) -> None:
    domain = make_domain(args.domain)
    dev = evaluation_set(domain, "dev")
    RESULTS.mkdir(parents=True, exist_ok=True)
    name = args.domain.replace(":", "-")
    variants = [(v, parse_variant(v)) for v in args.variants]  # every variant checked before any work
    for seed in args.seeds:
        model = CausalInfoGAN.load(args.checkpoints / f"{name}-seed{seed}", domain, protocol="imagined")
        built: dict[ImaginedConfig, HallucinatedGraph] = {}
        for variant, overrides in variants:
            config = replace(ImaginedConfig(seed=seed), **overrides)
            t0 = time.perf_counter()
            # variants that differ only in the links of starts and goals share one graph's nodes and edges
            key = replace(config, **{f: ImaginedConfig.__dataclass_fields__[f].default for f in LINK_FIELDS})
            if key not in built:
                built[key] = HallucinatedGraph(model.model_, config)
            model.hallucinated_ = built[key].relinked(config)
            plans = model.plan_observations(dev.starts, dev.goals)
            metrics, verdicts = score(domain, dev, plans)
            failures = Counter(failure_kind(v.reason) for v in verdicts if not v.feasible)
            row = {"domain": args.domain, "seed": seed, "variant": variant, "config": asdict(config),
                   "dev": metrics["feasibility"],
                   "time_s": time.perf_counter() - t0, "failures": dict(failures)}
            tag = variant.replace("=", "").replace(",", "_").replace(".", "p") or "defaults"
            write_json(RESULTS / f"{name}_seed{seed}_{tag}.json", row)
            print(f"{args.domain} seed {seed} [{variant or 'defaults'}]: dev {100 * row['dev']:.2f}% "
                  f"({row['time_s']:.0f} s) {dict(failures)}", flush=True)
    write_atomic(RESULTS.parent / "imagined_sweep.md", table().encode())


def table() -> str:
    rows = [json.loads(p.read_text()) for p in sorted(RESULTS.glob("*.json"))]
    lines = ["Dev feasibility of the imagined planner per plan-time variant, on saved models "
             "(`python benchmarks/imagined_sweep.py`). A variant overrides the defaults of its day; each row's "
             "JSON has the whole config (rows made before the defaults of 2026-12-19 spell out the four fields "
             "that changed then).", ""]
    for domain in sorted({r["domain"] for r in rows}):
        rs = [r for r in rows if r["domain"] == domain]
        seeds = sorted({r["seed"] for r in rs})
        lines += [f"**{domain}**", "", "| variant | mean | " + " | ".join(f"seed {s}" for s in seeds) + " |",
                  "|---" * (len(seeds) + 2) + "|"]
        for variant in dict.fromkeys(r["variant"] for r in rs):
            by = {r["seed"]: r["dev"] for r in rs if r["variant"] == variant}
            mean = f"{100 * np.mean(list(by.values())):.2f}%" if len(by) == len(seeds) else "-"
            lines.append(f"| {variant or 'defaults'} | {mean} | " +
                         " | ".join(f"{100 * by[s]:.2f}%" if s in by else "-" for s in seeds) + " |")
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    try:
        main(tyro.cli(Args))
    except CiganError as e:
        sys.exit(f"error: {e}")
