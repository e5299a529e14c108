"""Rope data generation: speed end to end and per phase, and the simulator's statistics, as a markdown table.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/rope_data.py              # 10k frames (the issue's floor: <= 60 s)
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/rope_data.py --frames 2000 --save
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/rope_data.py --frames 7000 --check-tasks 20   # validate the check

Phases: simulating the pokes (numpy, all runs at once), rendering the camera frames (one cv2.polylines per frame) and
background subtraction (OpenCV filters on frames stacked as channels); `generate` runs all three. `--save` also times
writing the folder (`cigan.rope.dataset.save`: one PNG per raw frame). Statistics over every frame: link stretch
(|length / link − 1|, exact up to float rounding), joint bend against the limit, how far a hit and a miss move the
rope, and the background subtraction's IoU against the clean render.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tyro

from cigan.rope import dataset, render
from cigan.rope.simulator import RopeParams, curve_distance, joint_angles, link_lengths, simulate, state_distance


@dataclass
class Args:
    frames: int = 10_000
    """About this many frames (whole runs of pokes_per_run + 1 frames)."""
    pokes_per_run: int = 30
    """Pokes per run."""
    seed: int = 0
    """Data seed."""
    save: bool = False
    """Also time writing the folder to a temporary directory."""
    check_tasks: int = 0
    """If > 0: validate the exact check (cigan.rope.check) on this many held-out tasks: share of real paths, pixel
    crossfades and stay-then-jump plans it passes (a valid check passes real paths and rejects the controls)."""
    calib_pairs: int = 150
    """Real hits (and half as many misses) that calibrate the check."""
    min_distance: float = 0.25
    """Least curve distance between a task's start and goal."""


def main(args: Args) -> None:
    T = args.pokes_per_run + 1
    n_runs = max(1, round(args.frames / T))
    p = RopeParams()
    rows = []

    t = time.perf_counter()
    data = dataset.generate(n_runs, pokes_per_run=args.pokes_per_run, seed=args.seed)
    total = time.perf_counter() - t
    n = len(data)
    rows.append(("generate (end to end)", total, n / total))

    # Phases, timed separately on the same sizes.
    t = time.perf_counter()
    nodes, _ = simulate(n_runs, args.pokes_per_run, np.random.default_rng(args.seed), p)
    sim = time.perf_counter() - t
    rows.append(("  simulate pokes", sim, n / sim))
    rng = np.random.default_rng(1)
    bg, rope = render.backgrounds(rng, n_runs)
    flat = nodes.reshape(-1, p.n_nodes, 2)
    run_of = np.repeat(np.arange(n_runs), T)
    t = time.perf_counter()
    raw = render.render_frames(flat, run_of, bg, rope, rng)
    ren = time.perf_counter() - t
    rows.append(("  render camera frames", ren, n / ren))
    t = time.perf_counter()
    for r in range(n_runs):
        render.subtract_background(raw[r * T:(r + 1) * T], bg[r])
    sub = time.perf_counter() - t
    rows.append(("  background subtraction", sub, n / sub))
    if args.save:
        with tempfile.TemporaryDirectory() as tmp:
            t = time.perf_counter()
            dataset.save(data, Path(tmp) / "rope")
            sv = time.perf_counter() - t
        rows.append(("save folder (PNGs + npz)", sv, n / sv))

    print(f"### Rope data: {n} frames ({n_runs} runs × {T} frames), seed {args.seed}\n")
    print("| phase | seconds | frames/s |")
    print("|---|---|---|")
    for name, s, fps in rows:
        print(f"| {name} | {s:.2f} | {fps:,.0f} |")
    print(f"\n10k frames end to end: {10_000 / rows[0][2]:.1f} s (floor: at most 60 s on 2 CPU cores)\n")

    nd = data.nodes.astype(np.float64)
    stretch = np.abs(link_lengths(nd) / p.link - 1)
    bend = np.degrees(np.abs(joint_angles(nd)))
    pairs = data.pairs(1)
    hit = data.actions[pairs[:, 1], 3] == 1
    move = state_distance(nd[pairs[:, 0]], nd[pairs[:, 1]])
    cmove = curve_distance(nd[pairs[:, 0]], nd[pairs[:, 1]])
    clean = render.render_clean(data.nodes[::10])
    ious = np.array([render.iou(a > 0, b > 0) for a, b in zip(data.frames[::10], clean)])
    moved = data.pairs(1, moved_only=True)
    moved_hit = data.actions[moved[:, 1], 3] == 1
    print("| simulator statistic | value |")
    print("|---|---|")
    print(f"| link stretch, mean / max (float32 nodes) | {stretch.mean():.1e} / {stretch.max():.1e} |")
    print(f"| joint bend, median of per-frame max / max (limit {p.bend_limit_deg:g}°) | "
          f"{np.median(bend.max(axis=1)):.1f}° / {bend.max():.2f}° |")
    ee = np.linalg.norm(nd[:, -1] - nd[:, 0], axis=-1) / p.length
    print(f"| joint bend, mean / share of joints at the limit (kinks) | {bend.mean():.1f}° / "
          f"{(bend > p.bend_limit_deg - 0.1).mean():.1%} |")
    print(f"| end-to-end distance / rope length, median (1 = straight; crumpled ropes ≪ 1) | {np.median(ee):.2f} |")
    print(f"| share of pokes that miss | {1 - hit.mean():.3f} |")
    print(f"| largest node motion of a miss | {move[~hit].max():.2g} |")
    print(f"| largest node motion of a hit, median / p99 / max (poke {p.poke_min}–{p.poke_max}) | "
          f"{np.median(move[hit]):.3f} / {np.percentile(move[hit], 99):.3f} / {move[hit].max():.3f} |")
    print(f"| hits moving some node further than the poke's largest magnitude | {(move[hit] > p.poke_max).mean():.2%} |")
    print(f"| curve distance of a hit, median / max | {np.median(cmove[hit]):.3f} / {cmove[hit].max():.3f} |")
    print(f"| background subtraction IoU vs clean render, median / min (every 10th frame) | "
          f"{np.median(ious):.3f} / {ious.min():.3f} |")
    print(f"| no-op filter (pairs(moved_only)): hits kept / misses kept | "
          f"{moved_hit.sum() / hit.sum():.3f} / {(~moved_hit).sum() / max((~hit).sum(), 1):.3f} |")
    if args.check_tasks > 0:
        validate_check(data, args)


def validate_check(data: dataset.RopeData, args: Args) -> None:
    import torch

    from cigan.rope import check

    torch.set_num_threads(1)
    held = check.held_out_runs(data)
    t = time.perf_counter()
    cal = check.calibrate(data, runs=held, n_pairs=args.calib_pairs, seed=args.seed)
    t_cal = time.perf_counter() - t
    tk = check.tasks(data, n=args.check_tasks, runs=held, min_distance=args.min_distance, seed=args.seed)
    reference = data.subset(np.setdiff1d(data.runs(), held))
    kinds = {"real path": lambda i, j: check.real_path(data, i, j)[0],
             "crossfade": lambda i, j: check.crossfade(data.frames[i], data.frames[j]),
             "stay then jump": lambda i, j: check.stay_then_jump(data.frames[i], data.frames[j])}
    plans = [make(i, j) for make in kinds.values() for i, j in tk]
    starts = np.concatenate([data.nodes[tk[:, 0]]] * len(kinds))
    goals = np.concatenate([data.nodes[tk[:, 1]]] * len(kinds))
    t = time.perf_counter()
    verdicts = check.check_plans(plans, starts, goals, reference, cal)
    t_check = time.perf_counter() - t
    n = len(tk)
    print(f"\n### Exact check on {n} held-out tasks (start/goal 5–9 hits and ≥ {args.min_distance} apart), T = 10\n")
    print(f"calibrated on {cal.stats['n_hits']} hits + {cal.stats['n_misses']} misses in {t_cal:.0f} s: "
          f"gate {cal.gate:.3f}, one poke {cal.one_poke:.3f}, stay {cal.stay:.4f}; "
          f"checking {len(plans)} plans took {t_check:.0f} s ({t_check / len(plans):.2f} s/plan)\n")
    print("| plan | feasible | off the gate | with a jump | mean stays |")
    print("|---|---|---|---|---|")
    for k, name in enumerate(kinds):
        sm = check.summary(verdicts[k * n:(k + 1) * n])
        print(f"| {name} | {sm['feasible']:.0%} | {sm['off_gate']:.0%} | "
              f"{np.mean([v.n_jumps > 0 for v in verdicts[k * n:(k + 1) * n]]):.0%} | {sm['stays']:.1f} |")


if __name__ == "__main__":
    main(tyro.cli(Args))
