"""The evaluation harness: fit per seed, choose hyper-parameters on dev, report every seed on test."""

from __future__ import annotations

import time

import numpy as np
from tqdm import tqdm

from cigan.domains import PlanarDomain
from cigan.evaluation.methods import method_options, method_spec
from cigan.evaluation.metrics import score
from cigan.evaluation.pairs import evaluation_set
from cigan.evaluation.selection import BestOnDev
from cigan.evaluation.sweep import FitTask, run_tasks


def _mean_std(values: list[float | None]) -> tuple[float | None, float | None]:
    v = [x for x in values if x is not None]
    return (float(np.mean(v)), float(np.std(v))) if v else (None, None)


def evaluate(domain: PlanarDomain, method: str, seeds: int = 3, *, protocol: str = "data", save_plans: bool = False,
             progress: bool = True, grid: list[dict] | None = None, workers: int | None = None,
             ray_address: str | None = None, batch_seeds: bool = True) -> dict:
    """Fit `method` once per (seed, candidate) under `protocol` ("imagined" or "data", see `cigan.protocols`),
    pick the candidate with the best mean dev feasibility, and score every seed's model of that candidate on the
    test pairs. Returns a JSON-ready dict.

    grid: candidate hyper-parameters instead of the method's own. workers / ray_address: run the fits on Ray
    (`cigan.evaluation.sweep`; the same results as serially). batch_seeds: a method that can fit several seeds
    at once (Causal InfoGAN: `fit_together`, bit for bit as one by one) does so, one batch per worker."""
    spec = method_spec(method)
    options = method_options(method, protocol)
    grid = spec.grid if grid is None else grid
    test = evaluation_set(domain, "test")
    seed_list = list(range(seeds)) if spec.seeded else [0]
    groups = [[s] for s in seed_list]
    if batch_seeds and spec.batched and len(seed_list) > 1:
        n = max(1, min(workers or 1, len(seed_list)))  # one ensemble per worker
        groups = [seed_list[i::n] for i in range(n)]
    tasks = [FitTask(domain.name, method, tuple(g), c, params, options) for c, params in enumerate(grid)
             for g in groups]
    bar = tqdm(total=len(tasks), desc=f"{method} on {domain.name}", disable=not progress, leave=False)
    results = run_tasks(tasks, workers=workers, address=ray_address, progress=bar.update)
    bar.close()
    models = {(r.seed, r.candidate): r.model for r in results}
    fit_time = {(r.seed, r.candidate): r.fit_time_s for r in results}
    dev_scores = {(r.seed, r.candidate): r.dev_feasibility for r in results}
    batch = {(r.seed, r.candidate): r.batch_size for r in results}
    dev_sweep = [{"params": p, "dev_feasibility_mean": float(np.mean([dev_scores[s, c] for s in seed_list])),
                  "dev_feasibility_std": float(np.std([dev_scores[s, c] for s in seed_list]))}
                 for c, p in enumerate(grid)]
    chooser = BestOnDev()
    for c, d in enumerate(dev_sweep):
        chooser.offer(c, d["dev_feasibility_mean"])
    best = chooser.best  # ties: the first (smallest) candidate
    per_seed = []
    for seed in seed_list:
        model = models[seed, best]
        t0 = time.perf_counter()
        plans = model.plan_observations(test.starts, test.goals)
        plan_time = time.perf_counter() - t0
        metrics, verdicts = score(domain, test, plans)
        entry = {"seed": seed, **metrics, "dev_feasibility": dev_scores[seed, best],
                 "fit_time_s": fit_time[seed, best], "plan_time_s": plan_time}
        if batch[seed, best] > 1:  # fit_time_s is then the batch's time split evenly
            entry["fitted_together"] = batch[seed, best]
        if getattr(model, "restart_dev_", None):  # Causal InfoGAN's restarts (their time is in fit_time_s)
            entry["restart_dev_feasibility"] = list(model.restart_dev_)
        if save_plans:
            entry["plans"] = [{"start": s.tolist(), "goal": g.tolist(), "plan": None if p is None else p.tolist(),
                               "feasible": v.feasible, "reason": v.reason}
                              for s, g, p, v in zip(test.starts, test.goals, plans, verdicts)]
        per_seed.append(entry)
    result = {"domain": domain.name, "method": method, "protocol": protocol, "split": "test",
              "selected": grid[best], "selected_on": "dev", "n_seeds": len(seed_list), "dev_sweep": dev_sweep}
    for key in ("feasibility", "reach_rate", "no_plan_correct", "unreachable_detected", "path_length_ratio"):
        result[f"{key}_mean"], result[f"{key}_std"] = _mean_std([e[key] for e in per_seed])
    result["seeds"] = per_seed
    return result


def format_table(result: dict) -> str:
    """The table `cigan evaluate` prints: every seed (with its fit time and the time of its 400 test plans), then
    mean ± std, then the dev sweep."""

    def pct(x):
        return "   -  " if x is None else f"{100 * x:5.1f}%"

    lines = [f"{result['method']} on {result['domain']} — {result['protocol']} protocol, test split, "
             f"{result['n_seeds']} seed(s), selected on dev: {result['selected'] or 'no hyper-parameters'}",
             f"{'seed':>6} {'feasible':>9} {'reach':>7} {'no-plan ok':>11} {'unreach→∅':>10} {'len ratio':>10} "
             f"{'fit s':>8} {'plan s':>8}"]
    for e in result["seeds"]:
        ratio = "-" if e["path_length_ratio"] is None else f"{e['path_length_ratio']:.3f}"
        lines.append(f"{e['seed']:>6} {pct(e['feasibility']):>9} {pct(e['reach_rate']):>7} "
                     f"{pct(e['no_plan_correct']):>11} {pct(e['unreachable_detected']):>10} {ratio:>10} "
                     f"{e['fit_time_s']:>8.1f} {e['plan_time_s']:>8.1f}")
    m, s = result["feasibility_mean"], result["feasibility_std"]
    lines.append(f"{'mean':>6} {100 * m:5.1f}% ± {100 * s:.1f}")
    if len(result["dev_sweep"]) > 1:
        lines.append("dev sweep: " + ", ".join(
            f"{','.join(f'{k}={v}' for k, v in d['params'].items())}: {100 * d['dev_feasibility_mean']:.1f}%"
            for d in result["dev_sweep"]))
    return "\n".join(lines)
