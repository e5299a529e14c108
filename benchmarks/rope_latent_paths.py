"""Do real rope paths run straight in a model's latent space? The premise of the paper's straight-line planner.

    python benchmarks/rope_latent_paths.py --runs assets/models --models rope-cigan --data DATA \
        --out benchmarks/results/rope_latent_paths

Causal InfoGAN plans a rope task as the straight line between the codes of its start and goal. That line is a
plan only if real paths between such states run near it. For each of the benchmark's 57 tasks (the task list of a
`rope_plans.py` results.json), the frames of its real path (`check.real_path`, 10 frames, the real control) are
encoded (the model's amortised encoder by default), and measured in code space: the real path's length over the straight
distance from its first code to its last (1: straight), each real code's distance from the line's point at the
same step over that distance, and the real and the line's step lengths in units of T's σ (Causal InfoGAN: one
step of T moves a code by about σ per dimension). The reference: the same paths in the true state space (node
coordinates), and the straight line between their true start and goal states saved as states.npz (key "true
straight line") for `benchmarks/rope_steps.py`: is the straight line a poke plan with a perfect decoder?
Writes results.json, table.md and states.npz.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import tyro

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling benchmark scripts
from rope_plans import dev_runs  # noqa: E402

from cigan.errors import CiganError  # noqa: E402
from cigan.io import jsonable, write_atomic, write_json, write_npz  # noqa: E402
from cigan.rope import check, dataset  # noqa: E402
from cigan.rope.model import RopeAbstraction, transition_sigma  # noqa: E402

RESULTS = Path(__file__).parent / "results"


@dataclass
class Args:
    runs: Path = Path("assets/models")
    models: tuple[str, ...] = ("rope-cigan",)
    checkpoint: str = "checkpoint"
    data: Path = Path("runs/rope-data")
    tasks_from: Path = RESULTS / "rope_plans_tracked/seed2_with_replay/results.json"
    """A rope_plans.py results.json whose `tasks` (start, goal frame pairs) are measured."""
    dev: bool = False
    """Measure the dev runs' paths instead of --tasks-from's (`dev_tasks`), to choose a setting without reading the
    tasks' held-out runs."""
    n_frames: int = 10
    encoder: str = "amortised"
    """amortised (milliseconds), hybrid (the plans' encoding: E plus a short latent search, ~1.5 s an image) or
    search: a loose encoder adds its error to every step, so a tighter one separates that from the geometry."""
    threads: int = 1
    out: Path = RESULTS / "rope_latent_paths"


def dev_tasks(data, n: int = 40, hold_out: float = 0.2, calib_share: float = 0.2) -> np.ndarray:
    """`n` tasks chosen as the benchmark's are (`check.tasks`: 5–9 hits and at least 0.25 apart) in the dev runs
    (`rope_plans.dev_runs`: the training runs just before the check's calibration runs; 48 runs hold about 55)."""
    train_runs = np.setdiff1d(data.runs(), check.held_out_runs(data, hold_out))
    return check.tasks(data, n, runs=dev_runs(train_runs, calib_share))


def path_geometry(codes: np.ndarray) -> dict[str, np.ndarray]:
    """Per path (n, T, d): `tortuosity` (its length over the distance between its ends), `off_line` (the largest
    distance of a code from the straight line's point at its step, over that distance), `step` (its consecutive
    steps' lengths, (n, T-1)) and `line_step` (the straight line's step length, (n,))."""
    codes = np.asarray(codes, np.float64)
    if codes.ndim != 3 or codes.shape[1] < 2:
        raise CiganError(f"path_geometry needs codes shaped (n, T >= 2, d), got {codes.shape}")
    a, b = codes[:, :1], codes[:, -1:]
    dist = np.linalg.norm(b[:, 0] - a[:, 0], axis=-1)
    step = np.linalg.norm(np.diff(codes, axis=1), axis=-1)
    w = np.linspace(0.0, 1.0, codes.shape[1])[None, :, None]
    line = (1 - w) * a + w * b
    safe = np.maximum(dist, 1e-12)
    return {"tortuosity": step.sum(1) / safe, "off_line": np.linalg.norm(codes - line, axis=-1).max(1) / safe,
            "step": step, "line_step": dist / (codes.shape[1] - 1)}


def summary(g: dict[str, np.ndarray], variant: str, encoder: str, code_dim: int, sigma: float = float("nan")
            ) -> dict:
    """A table row of `path_geometry`'s numbers; the steps also in steps of T (about σ per code dimension) when the
    model has a T (σ > 0)."""
    unit = sigma * np.sqrt(code_dim) if sigma > 0 else float("nan")
    real, line = float(np.median(g["step"])), float(np.median(g["line_step"]))
    return {"variant": variant, "encoder": encoder, "code_dim": code_dim, "t_sigma": sigma,
            "tortuosity_median": float(np.median(g["tortuosity"])),
            "tortuosity_q1_q3": np.percentile(g["tortuosity"], [25, 75]).tolist(),
            "off_line_median": float(np.median(g["off_line"])), "real_step_median": real, "line_step_median": line,
            "real_step_in_t_steps": real / unit, "line_step_in_t_steps": line / unit,
            "per_task": {k: v.tolist() for k, v in g.items()}}


def main(args: Args) -> dict:
    torch.set_num_threads(args.threads)
    try:
        tasks = None if args.dev else np.asarray(json.loads(args.tasks_from.read_text())["tasks"])
    except (OSError, ValueError, KeyError) as e:
        raise SystemExit(f"error: {args.tasks_from}: no task list ({type(e).__name__}: {e})") from None
    try:
        data = dataset.load(args.data)
        tasks = dev_tasks(data) if args.dev else tasks
    except CiganError as e:
        raise SystemExit(f"error: {e}") from None
    idx = np.stack([check.real_path(data, a, b, args.n_frames)[1] for a, b in tasks])  # (n, T) frame indices
    true = data.nodes[idx].astype(np.float64)  # (n, T, L, 2): the reference, the real paths in the true state space
    rows = {"true rope states": summary(path_geometry(true.reshape(*idx.shape, -1)), "reference", "none",
                                        int(true[0, 0].size))}
    # the straight line between the true start and goal states, as states a step test can read (rope_steps.py)
    w = np.linspace(0.0, 1.0, args.n_frames)[None, :, None, None]
    args.out.mkdir(parents=True, exist_ok=True)
    write_npz(args.out / "states.npz", **{"true straight line": ((1 - w) * true[:, :1] + w * true[:, -1:])
                                          .astype(np.float32)})
    for name in args.models:
        try:
            ab = RopeAbstraction.load(args.runs / name / args.checkpoint)
        except CiganError as e:
            raise SystemExit(f"error: {e}") from None
        codes = ab.encode_full(data.frames[idx.ravel()], args.encoder)["s"].numpy().reshape(*idx.shape, -1)
        sigma = transition_sigma(ab.model_)
        r = rows[name] = summary(path_geometry(codes), ab.model_.config.variant, args.encoder,
                                 int(codes.shape[-1]), sigma)
        print(f"{name}: real paths {r['tortuosity_median']:.2f}x the straight distance (median), off the line by "
              f"{r['off_line_median']:.2f} of it; steps: real {r['real_step_median']:.3f}, line "
              f"{r['line_step_median']:.3f} (T's sigma {sigma:.3f})", flush=True)
    command = "python benchmarks/rope_latent_paths.py " + " ".join(sys.argv[1:])
    write_json(args.out / "results.json", jsonable({"command": command,
                                                    "tasks_from": "dev runs" if args.dev else str(args.tasks_from),
                                                    "n_tasks": len(tasks), "models": rows}))
    what = "dev tasks" if args.dev else "tasks"
    lines = ["# Real rope paths in the latent space", "", f"`{command}` — {len(tasks)} {what}, their real paths "
             f"({args.n_frames} frames) encoded by each model's {args.encoder} encoding.", "",
             "| model | real path length / straight distance (median, IQR) | largest distance from the line / straight "
             "distance (median) | real step (median) | the line's step (median) | in steps of T (real / line) |",
             "|---|---|---|---|---|---|"]
    for name, r in rows.items():
        q1, q3 = r["tortuosity_q1_q3"]
        lines.append(f"| {name} ({r['variant']}) | {r['tortuosity_median']:.2f} ({q1:.2f}–{q3:.2f}) | "
                     f"{r['off_line_median']:.2f} | {r['real_step_median']:.3f} | {r['line_step_median']:.3f} | "
                     + (f"{r['real_step_in_t_steps']:.2f} / {r['line_step_in_t_steps']:.2f} |"
                        if np.isfinite(r["real_step_in_t_steps"]) else "– (no T) |"))
    text = "\n".join(lines) + "\n"
    write_atomic(args.out / "table.md", text.encode())
    print(text)
    return rows


if __name__ == "__main__":
    main(tyro.cli(Args))
