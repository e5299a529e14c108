"""Markdown table of Causal InfoGAN's test feasibility beside the best baseline and the references.

    cigan evaluate --domain DOMAIN --method cigan --seeds 3 --out benchmarks/results/DOMAIN_cigan.json   # each domain
    python benchmarks/cigan_table.py

Reads benchmarks/results/*_cigan.json (written by the commands above) and the baselines' JSON (written by
benchmarks/baselines.py), and prints the table the README shows.
"""

from __future__ import annotations

import json
from pathlib import Path

RESULTS = Path(__file__).parent / "results"
PAPER = {"tunnels": "98%", "door-key": "98%", "rescaled-door-key": "97%"}


def main() -> None:
    print("| domain | Causal InfoGAN (per seed) | train time per seed | K-means | temporal K-means | "
          "reachable-straight | paper |")
    print("|---|---|---|---|---|---|---|")
    for path in sorted(RESULTS.glob("*_cigan.json")):
        r = json.loads(path.read_text())
        name = path.name[: -len("_cigan.json")]
        other = {m: json.loads((RESULTS / f"{name}_{m}.json").read_text())["feasibility_mean"]
                 for m in ("kmeans", "temporal-kmeans", "reachable-straight") if (RESULTS / f"{name}_{m}.json").exists()}
        seeds = " ".join(f"{100 * e['feasibility']:.1f}" for e in r["seeds"])
        times = " / ".join(f"{e['fit_time_s']:.0f} s" for e in r["seeds"])
        cells = [f"{100 * other[m]:.1f}%" if m in other else "-" for m in ("kmeans", "temporal-kmeans", "reachable-straight")]
        print(f"| {r['domain']} | {100 * r['feasibility_mean']:.1f}% ± {100 * r['feasibility_std']:.1f} ({seeds}) | "
              f"{times} | " + " | ".join(cells) + f" | {PAPER.get(r['domain'], '-')} |")


if __name__ == "__main__":
    main()
