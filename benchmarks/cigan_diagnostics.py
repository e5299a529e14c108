"""Why does a Causal InfoGAN seed fail? Train seeds and print dev feasibility beside a straddling diagnostic.

    python benchmarks/cigan_diagnostics.py --domain rescaled-door-key --seeds 0 1 2 [--set key_noise_std=0.3 ...]

For each seed: dev feasibility (fixed dev pairs, never the test set), reach rate, the share of data points whose
abstract state lies mostly in another region (tunnels: the other room; door-key: the other room or the other key
layer), the number of states used, and the training time. `--set FIELD=VALUE` overrides TrainConfig fields and
`--plan FIELD=VALUE` the planning options of CausalInfoGAN (graph, decoder, epsilon, ...), so a fix can be
tuned on dev before the 5-seed benchmark (benchmarks/table1.py) reports test numbers.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def regions(domain, obs: np.ndarray) -> np.ndarray | None:
    """Region id per observation, for the domains whose walls split the map into known parts."""
    if domain.name == "tunnels":
        return (obs[:, 1] > -0.1).astype(np.int64)  # the meridian
    if domain.key is not None:
        return 2 * domain.has_key(obs).astype(np.int64) + (obs[:, 1] > 0).astype(np.int64)
    return None


def _value(text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--domain", default="tunnels")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--set", nargs="*", default=[], help="TrainConfig overrides FIELD=VALUE (JSON values)")
    ap.add_argument("--plan", nargs="*", default=[], help="planning options FIELD=VALUE (graph, decoder, ...)")
    args = ap.parse_args()

    from cigan.causal_infogan import CausalInfoGAN, straddling_share
    from cigan.data import Dataset
    from cigan.domains import make_domain
    from cigan.evaluation.metrics import score
    from cigan.evaluation.pairs import evaluation_set

    domain = make_domain(args.domain)
    overrides = dict(kv.split("=", 1) for kv in args.set)
    planning = dict(kv.split("=", 1) for kv in args.plan)
    kwargs = {k: _value(v) for k, v in {**overrides, **planning}.items()}
    dev = evaluation_set(domain, "dev")
    rows = []
    for seed in args.seeds:
        data = Dataset.generate(domain, seed)
        t0 = time.perf_counter()
        model = CausalInfoGAN(domain, seed=seed, progress=False, **kwargs).fit(data)
        fit_s = time.perf_counter() - t0
        metrics, _ = score(domain, dev, model.plan_observations(dev.starts, dev.goals))
        obs = data.observations
        reg = regions(domain, obs)
        row = {"seed": seed, "dev_feasibility": metrics["feasibility"], "dev_reach_rate": metrics["reach_rate"],
               "straddling": None, "states_used": None, "fit_s": fit_s}
        if model.model_.latent.discrete:
            labels = model.model_.encode_index(obs)
            row["states_used"] = int(len(np.unique(labels)))
            if reg is not None:
                row["straddling"] = straddling_share(labels, reg)
        rows.append(row)
        strad = "-" if row["straddling"] is None else f"{100 * row['straddling']:.2f}%"
        print(f"seed {seed}: dev {100 * row['dev_feasibility']:.1f}%  reach {100 * (row['dev_reach_rate'] or 0):.1f}%  "
              f"straddling {strad}  states {row['states_used']}  fit {fit_s:.0f} s", flush=True)
    feas = [r["dev_feasibility"] for r in rows]
    print(f"{args.domain} {' '.join(args.set + args.plan) or '(defaults)'}: dev mean {100 * np.mean(feas):.1f}% "
          f"(min {100 * np.min(feas):.1f}%)")


if __name__ == "__main__":
    main()
