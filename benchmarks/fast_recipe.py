"""Table 1's 5 seeds in a minute and a half: the fast recipe (`TrainConfig.fast`) timed and scored beside the default.

    python benchmarks/fast_recipe.py --domains tunnels                 # writes results/fast_recipe/tunnels_fast.json
    python benchmarks/fast_recipe.py --domains tunnels --recipe default
    python benchmarks/fast_recipe.py --table-only                      # results/fast_recipe.md from the JSON

For a domain, its 5 seeds are trained as one ensemble (`cigan.model.ensemble.train_ensemble`: the GAN phase batched
over the seeds), then each seed's coverage fine-tune and reachability critic (`attach_imagination`); each phase
is timed, the machine described. Every seed is then scored on the domain's fixed dev and test pairs under the
imagined protocol (the hallucinated graph and the critic: Table 1's headline row) and the data protocol (one run,
no restarts). Nothing is chosen on test: the recipe's steps were picked on tunnels dev (docs/decisions.md, "A fast
recipe"); the other domains are run as they come.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import torch
import tyro

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling benchmark scripts

from cigan.causal_infogan import CausalInfoGAN  # noqa: E402
from cigan.data import Dataset  # noqa: E402
from cigan.domains import make_domain  # noqa: E402
from cigan.io import write_atomic, write_json  # noqa: E402
from cigan.model.config import TrainConfig  # noqa: E402
from cigan.model.ensemble import train_ensemble  # noqa: E402
from cigan.model.train import attach_imagination  # noqa: E402
import run as run_suite  # noqa: E402
from imagined import score_splits  # noqa: E402

RESULTS = Path(__file__).parent / "results" / "fast_recipe"


@dataclass
class Args:
    domains: list[str] = field(default_factory=lambda: ["tunnels"])
    seeds: int = 5
    recipe: Literal["fast", "default"] = "fast"
    """"fast": `TrainConfig.fast()`; "default": `TrainConfig()` (Table 1's recipe), for the time beside it."""
    no_score: bool = False
    """Time the training only."""
    iterations: int | None = None
    """Override the recipe's GAN iterations (a smoke test; the post-GAN phases are capped by them)."""
    table_only: bool = False


def machine() -> dict:
    """`run.machine()` (the CPU, cores, versions) with the 1-minute load average now."""
    return {**run_suite.machine(), "load_average_1min": os.getloadavg()[0]}


def config(recipe: str, seed: int, iterations: int | None = None) -> TrainConfig:
    more = {} if iterations is None else {"iterations": iterations}
    return TrainConfig.fast(seed=seed, **more) if recipe == "fast" else TrainConfig(seed=seed, **more)


def run(domain_name: str, seeds: list[int], recipe: str, score: bool, iterations: int | None = None) -> dict:
    domain = make_domain(domain_name)
    datas = [Dataset.generate(domain, s) for s in seeds]
    configs = [config(recipe, s, iterations) for s in seeds]
    out = {"domain": domain_name, "recipe": recipe, "seeds": seeds, "machine_before": machine(),
           "config": configs[0].to_dict()}
    t0 = time.perf_counter()
    models = train_ensemble(domain, datas, configs, imagination=False)
    out["gan_phase_s"] = time.perf_counter() - t0
    post = []
    for model, data in zip(models, datas):
        t1 = time.perf_counter()
        attach_imagination(model, data)
        post.append(time.perf_counter() - t1)
    out["post_gan_s"] = post
    out["train_s"] = out["gan_phase_s"] + sum(post)
    out["machine_after"] = machine()
    print(f"{domain_name} ({recipe}): {len(seeds)} seeds trained in {out['train_s']:.1f} s (GAN phase "
          f"{out['gan_phase_s']:.1f} s, coverage + critic {sum(post):.1f} s)", flush=True)
    if score:
        out["scores"] = {}
        for seed, model, data in zip(seeds, models, datas):
            abstraction = CausalInfoGAN.from_model(domain, model, data, protocol="imagined")
            entry = {"imagined": score_splits(domain, abstraction),
                     "data": score_splits(domain, abstraction.with_options(protocol="data"))}
            out["scores"][str(seed)] = entry
            print(f"  seed {seed}: imagined dev {100 * entry['imagined']['dev']['feasibility']:.2f}% test "
                  f"{100 * entry['imagined']['test']['feasibility']:.2f}%; data test "
                  f"{100 * entry['data']['test']['feasibility']:.2f}%", flush=True)
    return out


def per_seed(percents: list[float]) -> str:
    """"mean% (every seed)"."""
    return f"{np.mean(percents):.1f}% ({' '.join(f'{x:.1f}' for x in percents)})"


def default_imagined(domain: str, seeds: list[int]) -> str:
    """The default recipe's imagined test feasibility on these seeds, from `benchmarks/imagined.py`'s results (the
    same seeds and recipe, each trained alone: Table 1's imagined row), or "-" where one is missing."""
    paths = [RESULTS.parent / "imagined" / f"{domain.replace(':', '-')}_seed{s}.json" for s in seeds]
    if not all(p.is_file() for p in paths):
        return "-"
    return per_seed([100 * json.loads(p.read_text())["planners"]["imagined"]["test"]["feasibility"] for p in paths])


def table() -> str:
    rows = [json.loads(p.read_text()) for p in sorted(RESULTS.glob("*.json"))]
    lines = ["| domain | recipe | 5 seeds trained in | GAN phase | coverage + critic | imagined test (every seed) | "
             "imagined dev | data test (every seed) | default recipe's imagined test (`imagined.py`) | machine |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: (r["domain"], r["recipe"] != "default")):
        cells = ["-", "-", "-"]
        if "scores" in r:
            def per(protocol: str, split: str) -> list[float]:
                return [100 * r["scores"][str(s)][protocol][split]["feasibility"] for s in r["seeds"]]
            it, dv, da = per("imagined", "test"), per("imagined", "dev"), per("data", "test")
            cells = [per_seed(it), f"{np.mean(dv):.1f}%", per_seed(da)]
        m = r["machine_before"]
        lines.append(f"| {r['domain']} | {r['recipe']} | **{r['train_s']:.0f} s** | {r['gan_phase_s']:.0f} s | "
                     f"{sum(r['post_gan_s']):.0f} s | {cells[0]} | {cells[1]} | {cells[2]} | "
                     f"{default_imagined(r['domain'], r['seeds'])} | {m['cpu']} "
                     f"({m['cores']} cores), load {m['load_average_1min']:.1f} → "
                     f"{r['machine_after']['load_average_1min']:.1f} |")
    return "\n".join(lines) + "\n"


def main(args: Args) -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    if not args.table_only:
        for domain in args.domains:
            result = run(domain, list(range(args.seeds)), args.recipe, not args.no_score, args.iterations)
            name = domain.replace(":", "-")
            write_json(RESULTS / f"{name}_{args.recipe}.json", result)
    text = table()
    write_atomic(RESULTS.parent / "fast_recipe.md", text.encode())
    print(text)


if __name__ == "__main__":
    main(tyro.cli(Args))
