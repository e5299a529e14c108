"""Evaluation without an oracle (recorded data, `cigan.sources.domain`): what can be measured on held-out episodes.

Feasibility is not measured — nothing knows the data's walls. Per fitted model, on the held-out episodes:
  * `transition_log_lik`: the mean of log P(s'|s) over held-out real pairs (o_t, o_{t+k}) whose abstract states
    differ (s = encode(o), s' = encode(o')), P being the model's planning graph (the counted data graph, or T);
    P is floored at LOG_FLOOR's exponent, so a transition the graph has never seen costs log 1e-6 instead of -inf;
    `moved_share` is the share of pairs whose states differ (the rest stay in one state and are not scored);
    methods without an abstract graph (the replay graph) have no value (None);
  * `path_exists`: the share of held-out real pairs for which the method plans a path from o to o';
  * `planned` and the plan lengths (`median_hops`, `median_length`, data units): over N_PAIRS start/goal pairs
    drawn independently from the held-out observations, as the oracle domains' test pairs are drawn.
Every candidate of a method's grid is reported: without feasibility there is nothing to choose one on.
"""

from __future__ import annotations

import time

import numpy as np
from tqdm import tqdm

from cigan.abstraction import Abstraction
from cigan.data import Dataset
from cigan.evaluation.methods import GENERATIVE, method_options, method_spec
from cigan.evaluation.pairs import N_PAIRS
from cigan.sources.domain import NOT_MEASURED, TrajectoryDomain

LOG_FLOOR = np.log(1e-6)
PAIRS_SEED = 3_000_017
MAX_HELD_OUT_PAIRS = 2000
"""Held-out real pairs scored per model (a fixed random subset when there are more)."""


def held_out_pairs(domain: TrajectoryDomain) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(o, o') held-out real pairs (at most MAX_HELD_OUT_PAIRS) and (starts, goals): N_PAIRS independent draws."""
    o, o_next = domain.held_out_pairs()
    rng = np.random.default_rng(PAIRS_SEED)
    if len(o) > MAX_HELD_OUT_PAIRS:
        keep = np.sort(rng.choice(len(o), MAX_HELD_OUT_PAIRS, replace=False))
        o, o_next = o[keep], o_next[keep]
    valid = np.arange(domain.held_out_walks.shape[1])[None, :] < domain.held_out_lengths[:, None]
    obs = domain.held_out_walks[valid]
    return o, o_next, obs[rng.integers(len(obs), size=N_PAIRS)], obs[rng.integers(len(obs), size=N_PAIRS)]


def score_held_out(domain: TrajectoryDomain, model, pairs: tuple[np.ndarray, ...]) -> dict:
    """The measures of the module doc for one fitted model."""
    o, o_next, starts, goals = pairs
    graph = model.transition_graph() if isinstance(model, Abstraction) else None  # references have none
    log_lik = moved = None
    if graph is not None:
        s, s_next = np.asarray(model.encode(o)), np.asarray(model.encode(o_next))
        differ = s != s_next
        moved = float(differ.mean())
        if differ.any():
            p = graph.transition[s[differ], s_next[differ]]
            log_lik = float(np.mean(np.log(np.maximum(p, np.exp(LOG_FLOOR)))))
    real = model.plan_observations(o, o_next)
    plans = model.plan_observations(starts, goals)
    found = [p for p in plans if p is not None]
    lengths = [float(np.linalg.norm(np.diff(domain.to_data(p), axis=0), axis=1).sum()) for p in found]
    return {"transition_log_lik": log_lik, "moved_share": moved,
            "path_exists": float(np.mean([p is not None for p in real])),
            "planned": len(found) / len(plans),
            "median_hops": float(np.median([len(p) - 1 for p in found])) if found else None,
            "median_length": float(np.median(lengths)) if found else None}


def _mean(values: list) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.mean(v)) if v else None


def evaluate_held_out(domain: TrajectoryDomain, method: str, seeds: int = 3, *, protocol: str = "data",
                      progress: bool = True) -> dict:
    """Fit `method` once per (seed, candidate) on the training episodes and score each on the held-out ones.
    Returns a JSON-ready dict (feasibility: null, with `feasibility_note` saying why)."""
    spec = method_spec(method)
    options = method_options(method, protocol)
    if method in GENERATIVE:
        options["restarts"] = 1  # restarts choose by dev feasibility, which recorded data cannot measure
    pairs = held_out_pairs(domain)
    seed_list = list(range(seeds)) if spec.seeded else [0]
    bar = tqdm(total=len(seed_list) * len(spec.grid), desc=f"{method} on {domain.source}", disable=not progress,
               leave=False)
    candidates = []
    for params in spec.grid:
        per_seed = []
        for seed in seed_list:
            t0 = time.perf_counter()
            model = spec.make(domain, seed=seed, **params, **options).fit(Dataset.generate(domain, seed))
            entry = {"seed": seed, "fit_time_s": time.perf_counter() - t0, **score_held_out(domain, model, pairs)}
            per_seed.append(entry)
            bar.update()
        keys = [k for k in per_seed[0] if k not in ("seed", "fit_time_s")]
        candidates.append({"params": params, **{f"{k}_mean": _mean([e[k] for e in per_seed]) for k in keys},
                           "seeds": per_seed})
    bar.close()
    return {"domain": domain.name, "data": domain.summary(), "method": method, "protocol": protocol,
            "split": "held-out episodes", "n_seeds": len(seed_list), "feasibility_mean": None,
            "feasibility_note": NOT_MEASURED, "n_held_out_pairs": len(pairs[0]), "n_start_goal_pairs": len(pairs[2]),
            "candidates": candidates}


def format_held_out(result: dict) -> str:
    """The table `cigan evaluate --data` prints: one row per candidate (means over seeds)."""

    def num(x, fmt):
        return "-" if x is None else format(x, fmt)

    def pct(x):
        return "-" if x is None else f"{100 * x:.1f}%"

    lines = [f"{result['method']} on {result['data']} — {result['protocol']} protocol, {result['n_seeds']} seed(s)",
             f"{result['feasibility_note']}; measured on the held-out episodes: {result['n_held_out_pairs']} real "
             f"pairs, {result['n_start_goal_pairs']} start/goal pairs",
             f"{'candidate':>16} {'log P(s′|s)':>12} {'moved':>7} {'path exists':>12} {'planned':>8} "
             f"{'hops':>6} {'length':>9}"]
    for c in result["candidates"]:
        name = ",".join(f"{k}={v}" for k, v in c["params"].items()) or "-"
        lines.append(f"{name:>16} {num(c['transition_log_lik_mean'], '.3f'):>12} "
                     f"{pct(c['moved_share_mean']):>7} {pct(c['path_exists_mean']):>12} {pct(c['planned_mean']):>8} "
                     f"{num(c['median_hops_mean'], '.1f'):>6} {num(c['median_length_mean'], '.3g'):>9}")
    return "\n".join(lines)
