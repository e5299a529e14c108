"""How the batched ensemble's rate grows with its members: model-iterations per second of `train_ensemble` on
tunnels (the default TrainConfig, GAN phase only) for E members, on one thread and on torch's default threads, with
the plain reference (`benchmarks/reference_step.py`) and one `train()` timed in the same run for scale.

    python benchmarks/ensemble_scaling.py     # E = 1, 2, 5, 10, 20: results/ensemble_scaling.json and .md
    python benchmarks/ensemble_scaling.py --members 1 5 --iterations 60 --out /tmp/x.json

Each run is timed `--rounds` times, interleaved, and the best kept (the machine may be shared); the time includes
building the members (`prepare`), as a user's call does.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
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


@dataclass
class Args:
    members: list[int] = field(default_factory=lambda: [1, 2, 5, 10, 20])
    """Ensemble sizes to time."""
    iterations: int = 150
    """GAN iterations per timed run."""
    rounds: int = 2
    """Timed rounds of each measurement, interleaved; the best is kept."""
    out: Path = RESULTS / "ensemble_scaling.json"


def measure(args: Args) -> dict:
    from reference_step import Reference
    from run import best_times, machine, reference_run

    domain = make_domain("tunnels")
    datas = [Dataset.generate(domain, s) for s in range(max(args.members))]
    n = args.iterations
    cfg = dict(iterations=n, critic_iterations=0, log_every=n)
    threads = sorted({1, torch.get_num_threads()})
    ref = Reference(torch.as_tensor(datas[0].o, dtype=torch.float32),
                    torch.as_tensor(datas[0].o_next, dtype=torch.float32))

    runs = {("reference", 1, 1): reference_run(ref, n, 1),
            ("train", 1, 1): lambda: train(domain, datas[0], TrainConfig(seed=0, **cfg), progress=False)}
    for e in args.members:
        for k in threads:
            runs[("ensemble", e, k)] = (lambda e=e, k=k: train_ensemble(
                domain, datas[:e], [TrainConfig(seed=s, num_threads=k, **cfg) for s in range(e)]))
    train_ensemble(domain, datas[:1], [TrainConfig(seed=0, iterations=5, log_every=5, critic_iterations=0)])  # warm
    best = best_times(runs, args.rounds)
    rows = [{"what": what, "members": e, "threads": k, "best_s": s, "model_iterations_per_s": e * n / s}
            for (what, e, k), s in best.items()]
    return {"machine": machine(), "iterations": n, "rounds": args.rounds, "rows": rows}


def table(result: dict) -> str:
    """The README's table: model-iterations per second and the ratio to the reference, per size and threads."""
    rows = result["rows"]
    ref = next(r for r in rows if r["what"] == "reference")["model_iterations_per_s"]
    one = next(r for r in rows if r["what"] == "train")["model_iterations_per_s"]
    threads = sorted({r["threads"] for r in rows if r["what"] == "ensemble"})
    m = result["machine"]
    lines = [f"Made by `python benchmarks/ensemble_scaling.py` on {m['cpu']} ({m['cores']} cores), torch {m['torch']}, "
             f"{result['iterations']} GAN iterations per run, best of {result['rounds']}: the plain reference "
             f"{ref:.1f} it/s and one `train()` {one:.1f} it/s (one thread each).", "",
             "| members | " + " | ".join(f"{k} thread{'s' * (k > 1)}: model-it/s (× the reference)" for k in threads)
             + " |", "|---|" + "---|" * len(threads)]
    for e in sorted({r["members"] for r in rows if r["what"] == "ensemble"}):
        cells = [next(r for r in rows if r["what"] == "ensemble" and r["members"] == e and r["threads"] == k)
                 ["model_iterations_per_s"] for k in threads]
        lines.append(f"| {e} | " + " | ".join(f"{c:.1f} ({c / ref:.2f}×)" for c in cells) + " |")
    return "\n".join(lines) + "\n"


def main(args: Args) -> dict:
    result = measure(args)
    write_json(args.out, result)
    text = table(result)
    write_atomic(args.out.with_suffix(".md"), text.encode())
    print(text)
    return result


if __name__ == "__main__":
    main(tyro.cli(Args))
