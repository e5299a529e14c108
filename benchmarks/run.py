"""The benchmark suite in one run, on the machine it runs on: writes benchmarks/results/bench.json and bench.md (the
README's table, with the machine described).

    python benchmarks/run.py            # the full suite
    python benchmarks/run.py --quick    # fewer iterations, clicks and domains (a minute or two)

Measured, in one process, in this order:
  * 2D training (tunnels, the default TrainConfig, GAN phase): iterations per second of the plain PyTorch reference
    (`benchmarks/reference_step.py`), of `cigan.model.train` (one model), of 5 seeds trained one after another and
    of the same 5 seeds as one batched ensemble (`cigan.model.ensemble`, bit for bit the same models; on the
    process's threads). The reference runs on one thread and on torch's default (the cores), the faster kept. Each
    is timed `--rounds` times, interleaved, and the best round kept, since the machine may be shared; the claims
    are the ratios between them, measured in the same run.
  * per domain, one seed of the Table-1 recipe (the default TrainConfig): the GAN phase's iterations per second over
    `--iterations` iterations and the post-GAN phases (coverage fine-tune, reachability critic) timed in full; the
    time of one seed of the recipe projected from them (a seed that needs restarts takes that again per restart);
  * image (rope) training: seconds per iteration of `train_rope` with the default `rope_config` (w = 16, batch 64)
    on generated rope data;
  * with `--table1`: Table 1's 5 seeds of Causal InfoGAN on tunnels at the full 8,000 iterations as one ensemble
    (and again with the fast recipe, `TrainConfig.fast`),
    the GAN phase and the post-GAN phases (coverage, critic) timed separately.
  * click to plan: the explorer's planners under each protocol it offers (the default "imagined" and "data") on
    every shipped 2D domain (`explorer_latency.measure`: the server time of a goal click, both plans computed,
    judged and drawn), p50 and p95; and the rope model's click (`rope_latency.measure`: the generated plan, and
    the exact check shown after it);
  * explorer launch to ready to click (`explorer_launch.launch_once`, the README's command, an empty fit cache);
  * data generation: training transitions per second of `Dataset.generate` per domain;
  * peak memory: the largest resident set of this process (training, the explorers of the click measure).
"""

from __future__ import annotations

import json
import os
import platform
import resource
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import torch
import tyro

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling benchmark scripts

from cigan.data import Dataset  # noqa: E402
from cigan.domains import make_domain  # noqa: E402
from cigan.io import write_atomic, write_json  # noqa: E402
from cigan.model.config import TrainConfig  # noqa: E402
from cigan.model.ensemble import train_ensemble  # noqa: E402
from cigan.model.train import train  # noqa: E402

RESULTS = Path(__file__).parent / "results"
SEEDS = (0, 1, 2, 3, 4)


@dataclass
class Args:
    quick: bool = False
    """Fewer iterations (60), clicks (10) and domains (tunnels, maze:serpentine), one launch."""
    iterations: int = 300
    """Training iterations per timed run (the per-iteration cost does not depend on the run's length)."""
    rounds: int = 2
    """Timed rounds of each training measurement, interleaved; the best is kept."""
    clicks: int = 30
    """Goal clicks per domain."""
    launches: int = 3
    """Explorer launches (the median is kept)."""
    rope_iterations: int = 20
    """Rope training iterations timed (after 2 untimed ones)."""
    rope_pairs: int = 12
    """Start/goal pairs of the rope click."""
    table1: bool = False
    """Also train Table 1's 5 seeds on tunnels at the full default iterations as one ensemble (minutes)."""
    out: Path = RESULTS
    """Folder of bench.json and bench.md."""
    table_only: bool = False
    """Only rebuild bench.md (bench-quick.md with --quick) from its JSON."""


def machine() -> dict:
    try:
        model = next(line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                     if line.startswith("model name"))
    except (OSError, StopIteration):
        model = platform.processor() or "unknown"
    return {"cpu": model, "cores": os.cpu_count(), "python": platform.python_version(), "torch": torch.__version__,
            "platform": platform.platform(), "load_at_start": os.getloadavg()}


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def best_times(runs: dict, rounds: int) -> dict:
    """The best of `rounds` wall times of each callable in `runs`, the rounds interleaved (the machine may be
    shared: a slow spell then costs every run a round, not one run all of them)."""
    best = {k: float("inf") for k in runs}
    for _ in range(rounds):
        for k, fn in runs.items():
            best[k] = min(best[k], _timed(fn))
    return best


def reference_run(ref, n: int, threads: int):
    """A callable that takes `n` steps of the plain reference on `threads` torch threads, then restores torch's."""
    def run():
        restore = torch.get_num_threads()
        torch.set_num_threads(threads)
        try:
            for it in range(n):
                ref.step(TrainConfig(iterations=n).temperature_at(it))
        finally:
            torch.set_num_threads(restore)
    return run


def training(args: Args) -> dict:
    """Iterations per second of the reference, train(), 5 seeds serially and 5 seeds as one ensemble.

    The reference and the ensemble each run on one thread and on the machine's default (torch's: the cores), and
    each one's faster setting is its number — the reference's strongest setting against ours; train() on its
    config's one thread (two are no faster for one model)."""
    from reference_step import Reference

    domain = make_domain("tunnels")
    datas = [Dataset.generate(domain, s) for s in SEEDS]
    n = args.iterations
    cfg = dict(iterations=n, critic_iterations=0, log_every=max(1, n // 4))  # the GAN phase only
    ref = Reference(torch.as_tensor(datas[0].o, dtype=torch.float32), torch.as_tensor(datas[0].o_next, dtype=torch.float32))
    default_threads = torch.get_num_threads()
    runs = {"reference_1_thread": reference_run(ref, n, 1),
            f"reference_{default_threads}_threads": reference_run(ref, n, default_threads),
            "cigan": lambda: train(domain, datas[0], TrainConfig(seed=0, **cfg), progress=False),
            "serial_5": lambda: [train(domain, d, TrainConfig(seed=s, **cfg), progress=False)
                                 for s, d in zip(SEEDS, datas)],
            **{f"ensemble_5_{k}_thread{'s' * (k > 1)}": (lambda k=k: train_ensemble(
                domain, datas, [TrainConfig(seed=s, num_threads=k, **cfg) for s in SEEDS]))
               for k in sorted({1, default_threads})}}
    best = best_times(runs, args.rounds)
    ref_key = min((k for k in runs if k.startswith("reference")), key=best.get)
    ens_key = min((k for k in runs if k.startswith("ensemble")), key=best.get)
    its = {"reference": n / best[ref_key], "cigan": n / best["cigan"],
           "serial_5": len(SEEDS) * n / best["serial_5"], "ensemble_5": len(SEEDS) * n / best[ens_key],
           **{k: len(SEEDS) * n / best[k] for k in runs if k.startswith("ensemble")}}
    return {"iterations": n, "rounds": args.rounds, "best_s": best, "model_iterations_per_s": its,
            "reference_threads": ref_key.split("_", 1)[1].replace("_", " "),
            "ensemble_threads": ens_key.split("_", 2)[2].replace("_", " "), "default_threads": default_threads,
            "cigan_vs_reference": its["cigan"] / its["reference"],
            "ensemble_vs_reference": its["ensemble_5"] / its["reference"],
            "ensemble_vs_serial": its["ensemble_5"] / its["serial_5"],
            "seeds_per_hour_at_8000": 3600 * its["ensemble_5"] / TrainConfig().iterations}


def per_domain_training(args: Args, domains: list[str]) -> list[dict]:
    """One seed of the Table-1 recipe per domain, projected from timed parts: the GAN phase's rate over
    `args.iterations` iterations, and each post-GAN phase (G's coverage fine-tune, the reachability critic) over
    `args.iterations` of its own iterations (each phase's cost per iteration does not depend on its length)."""
    from cigan.model.train import attach_imagination

    default, n = TrainConfig(), args.iterations
    out = []
    for name in domains:
        domain = make_domain(name)
        data = Dataset.generate(domain, 0)
        cfg = TrainConfig(seed=0, iterations=n, critic_iterations=0, coverage_iterations=0, log_every=n)
        t0 = time.perf_counter()
        model = train(domain, data, cfg, progress=False)
        gan_rate = n / (time.perf_counter() - t0)
        # each phase timed with the other at one iteration
        coverage_rate = n / _timed(lambda: attach_imagination(model, data, coverage_iterations=n, critic_iterations=1))
        critic_rate = n / _timed(lambda: attach_imagination(model, data, coverage_iterations=1, critic_iterations=n))
        post = default.coverage_iterations / coverage_rate + default.critic_iterations / critic_rate
        out.append({"domain": name, "gan_iterations_per_s": gan_rate, "coverage_iterations_per_s": coverage_rate,
                    "critic_iterations_per_s": critic_rate, "post_gan_projected_s": post,
                    "one_seed_projected_s": default.iterations / gan_rate + post})
        print(f"  train {name}: GAN {gan_rate:.1f} it/s, coverage {coverage_rate:.1f} it/s, critic "
              f"{critic_rate:.1f} it/s", flush=True)
    return out


def rope_training(args: Args) -> dict:
    """Seconds per iteration of the rope image model's training (the default preset, one thread): two runs of
    2 and 2 + `rope_iterations` iterations, logging once each, so the difference is iterations only (no set-up,
    no logging)."""
    from cigan.rope.dataset import generate
    from cigan.rope.model import rope_config, train_rope

    data = generate(20, pokes_per_run=30, seed=0)
    short, n = 2, args.rope_iterations

    def run(iterations: int) -> float:
        cfg = rope_config(iterations=iterations, log_every=iterations)
        return _timed(lambda: train_rope(data, cfg, progress=False))

    per_it = (run(short + n) - run(short)) / n
    cfg = rope_config()
    return {"config": {"width": cfg.width, "batch": cfg.batch, "variant": cfg.variant}, "iterations": n,
            "s_per_iteration": per_it}


def rope_click(args: Args) -> dict:
    import rope_latency

    return rope_latency.measure(rope_latency.Args(pairs=args.rope_pairs))


def table1_seeds() -> dict:
    """Table 1's 5 seeds of Causal InfoGAN on tunnels as one ensemble: GAN phase, then the post-GAN phases of each
    seed (`attach_imagination`), with the default config (Table 1's recipe) and with `TrainConfig.fast()` (the
    same imagined test feasibility on tunnels, `benchmarks/fast_recipe.py`)."""
    import fast_recipe  # the same timed training (imported here: it imports this module for `machine`)

    out = {}
    for recipe in ("default", "fast"):
        r = fast_recipe.run("tunnels", list(SEEDS), recipe, score=False)
        out[recipe] = {"iterations": r["config"]["iterations"], "gan_phase_s": r["gan_phase_s"],
                       "post_gan_s": sum(r["post_gan_s"])}
    return {**out["default"], "fast": out["fast"]}


def clicks(args: Args, domains: list[str]) -> list[dict]:
    from cigan.names import PROTOCOLS
    from explorer import fitcache
    from explorer.app import Explorer
    import explorer_latency

    out = []
    for domain in domains:
        first = Explorer(domain, port=0, cache_dir=fitcache.DEFAULT_DIR)  # fills the fit cache: a second launch
        first.wait_ready(600)
        first.stop()
        for protocol in PROTOCOLS:
            la = explorer_latency.Args(domains=[domain], clicks=args.clicks, protocol=protocol)
            r = explorer_latency.measure(domain, la, fitcache.DEFAULT_DIR)
            out.append({k: r[k] for k in ("domain", "methods", "protocol", "clicks", "goal_ms_median", "goal_ms_p95",
                                          "goal_ms_max")})
            print(f"  click {domain} ({protocol}): p50 {r['goal_ms_median']:.1f} ms, p95 {r['goal_ms_p95']:.1f} ms",
                  flush=True)
    return out


def launch(args: Args) -> dict:
    import explorer_launch

    la = explorer_launch.Args(domain="tunnels", repeats=args.launches)
    clicks = explorer_launch.first_clicks(la.domain)
    runs = []
    with tempfile.TemporaryDirectory(prefix="cigan-bench-") as tmp:
        for r in range(args.launches):
            runs.append(explorer_launch.launch_once(la, Path(tmp) / f"cache{r}", clicks))
    return {"domain": "tunnels", "launches": len(runs),
            "ready_to_click_s_median": statistics.median(t["drawn"] for t in runs),
            "first_click_planned_s_median": statistics.median(t["planned"] for t in runs),
            "http_s_median": statistics.median(t["http"] for t in runs)}


def data_rate(domains: list[str]) -> list[dict]:
    out = []
    for name in domains:
        domain = make_domain(name)
        t0 = time.perf_counter()
        data = Dataset.generate(domain, 0)
        dt = time.perf_counter() - t0
        out.append({"domain": name, "transitions": int(data.trajectories.shape[0] * (data.trajectories.shape[1] - 1)),
                    "seconds": dt, "transitions_per_s": data.trajectories.shape[0] * (data.trajectories.shape[1] - 1) / dt})
    return out


def markdown(r: dict) -> str:
    m, t = r["machine"], r["training"]
    its = t["model_iterations_per_s"]
    flags = " --quick" if r["quick"] else (f" --rounds {t['rounds']}" * (t["rounds"] != Args.rounds)
                                          + f" --clicks {r['clicks'][0]['clicks']}" * (r["clicks"][0]["clicks"] != Args.clicks))
    lines = [f"Made by `python benchmarks/run.py{flags}{' --table1' if 'table1' in r else ''}`"
             f" on {m['cpu']} ({m['cores']} cores), torch {m['torch']}, Python {m['python']}; load average "
             f"{m['load_at_start'][0]:.1f} at the start, {m.get('load_at_end', [float('nan')])[0]:.1f} at the end "
             "(the machine may be shared: compare the ratios, measured in "
             "the same run, not the absolute numbers).", "",
             "| measure | value |", "|---|---|",
             f"| 2D training, plain PyTorch reference (one model; the faster of 1 and {t.get('default_threads', 1)} "
             f"threads: {t.get('reference_threads', '1 thread')}) | {its['reference']:.1f} it/s |",
             f"| 2D training, `cigan.model.train` (one model) | {its['cigan']:.1f} it/s (**{t['cigan_vs_reference']:.2f}×** "
             "the reference) |",
             f"| 2D training, 5 seeds one after another | {its['serial_5']:.1f} model-it/s |",
             f"| 2D training, 5 seeds as one batched ensemble (the faster of 1 and {t.get('default_threads', 1)} threads: "
             f"{t.get('ensemble_threads', '1 thread')}; on 1 thread {its.get('ensemble_5_1_thread', its['ensemble_5']):.1f}) | "
             f"{its['ensemble_5']:.1f} model-it/s (**"
             f"{t['ensemble_vs_serial']:.2f}×** serial, **{t['ensemble_vs_reference']:.2f}×** the reference) |",
             f"| ensemble: seeds of {TrainConfig().iterations:,} iterations per hour (GAN phase) | "
             f"{t['seeds_per_hour_at_8000']:.0f} |",
             f"| Table 1's 5 seeds × {TrainConfig().iterations:,} iterations, GAN phase, at the ensemble's measured rate "
             f"(projected, not timed) | {5 * TrainConfig().iterations / its['ensemble_5']:.0f} s (serially "
             f"{5 * TrainConfig().iterations / its['serial_5']:.0f} s) |"]
    for d in r.get("per_domain", []):
        lines.append(f"| one seed of the Table-1 recipe, {d['domain']} (GAN {TrainConfig().iterations:,} it, coverage "
                     f"{TrainConfig().coverage_iterations}, critic {TrainConfig().critic_iterations:,}), projected from "
                     f"their rates | GAN {d['gan_iterations_per_s']:.1f} it/s, post-GAN {d['post_gan_projected_s']:.0f} s; "
                     f"**{d['one_seed_projected_s']:.0f} s** a run (a seed using all 3 restarts: 3 runs) |")
    if "rope_training" in r:
        x = r["rope_training"]
        lines.append(f"| rope (image) training, w = {x['config']['width']}, batch {x['config']['batch']} | "
                     f"{x['s_per_iteration']:.2f} s/iteration ({1 / x['s_per_iteration']:.1f} it/s) |")
    if "table1" in r:
        x = r["table1"]
        lines.append(f"| Table 1's 5 seeds on tunnels, {x['iterations']:,} iterations, one ensemble | GAN phase "
                     f"{x['gan_phase_s']:.0f} s; coverage + critic phases {x['post_gan_s']:.0f} s |")
        if "fast" in x:
            f = x["fast"]
            lines.append(f"| Table 1's 5 seeds on tunnels, the fast recipe (`TrainConfig.fast`: {f['iterations']:,} "
                         f"iterations, grid critic), one ensemble | **{f['gan_phase_s'] + f['post_gan_s']:.0f} s** "
                         f"(GAN phase {f['gan_phase_s']:.0f} s; coverage + critic {f['post_gan_s']:.0f} s) |")
    for c in r["clicks"]:
        protocol = f", {c['protocol']} protocol" if "protocol" in c else ""
        lines.append(f"| click to plan, {c['domain']} ({' / '.join(c['methods'])}{protocol}), {c['clicks']} clicks | "
                     f"p50 {c['goal_ms_median']:.1f} ms, p95 {c['goal_ms_p95']:.1f} ms |")
    if "rope_click" in r:
        x = r["rope_click"]
        lines.append(f"| click to plan, rope (shipped model), {x['pairs']} pairs | generated plan p50 "
                     f"{x['plan_ms_median']:.0f} ms, p95 {x['plan_ms_p95']:.0f} ms; its exact check p50 "
                     f"{x['judge_ms_median']:.0f} ms, p95 {x['judge_ms_p95']:.0f} ms |")
    lines.append(f"| explorer launch to ready to click (tunnels, empty fit cache, median of {r['launch']['launches']}) | "
                 f"{r['launch']['ready_to_click_s_median']:.2f} s |")
    if "first_click_planned_s_median" in r["launch"]:
        lines.append(f"| explorer launch to its first click's plans drawn (models loaded, planners made) | "
                     f"{r['launch']['first_click_planned_s_median']:.2f} s |")
    for d in r["data"]:
        lines.append(f"| data generation, {d['domain']} | {d['transitions_per_s'] / 1e3:.0f}k transitions/s |")
    lines.append(f"| peak memory (resident) of the benchmark process: training, 2 explorers per domain, planning | "
                 f"{r['peak_rss_mb']:.0f} MB |")
    return "\n".join(lines) + "\n"


def main(args: Args) -> dict:
    name = "bench-quick" if args.quick else "bench"
    if args.table_only:
        text = markdown(json.loads((args.out / f"{name}.json").read_text()))
        write_atomic(args.out / f"{name}.md", text.encode())
        print(text)
        return {}
    if args.quick:
        args.iterations, args.rounds, args.clicks, args.launches = 60, 1, 10, 1
        args.rope_iterations, args.rope_pairs = 3, 2
    from explorer.registry import shipped_domains

    domains = ["tunnels", "maze:serpentine"] if args.quick else shipped_domains()
    r = {"quick": args.quick, "machine": machine()}
    steps = [("training", "training", lambda: training(args)),
             ("one seed per domain", "per_domain", lambda: per_domain_training(args, domains)),
             ("rope training", "rope_training", lambda: rope_training(args)),
             *([("Table 1's 5 seeds", "table1", table1_seeds)] if args.table1 else []),
             ("data generation", "data", lambda: data_rate(domains)),
             ("click to plan", "clicks", lambda: clicks(args, domains)),
             ("rope click", "rope_click", lambda: rope_click(args)),
             ("launch", "launch", lambda: launch(args))]
    for label, key, measure in steps:
        print(f"{label} ...", flush=True)
        r[key] = measure()
    # ru_maxrss is in kB on Linux. Only this process: a launched explorer forks from it, so the children's
    # figure would count this process's pages too.
    r["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    r["machine"]["load_at_end"] = os.getloadavg()
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / f"{name}.json", r)
    text = markdown(r)
    write_atomic(args.out / f"{name}.md", text.encode())
    print(text)
    return r


if __name__ == "__main__":
    main(tyro.cli(Args))
