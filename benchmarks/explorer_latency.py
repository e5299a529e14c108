"""Explorer latency: launch-to-ready time, and server time from a goal click to both plans drawn (target < 100 ms).

    .venv/bin/python benchmarks/explorer_latency.py                       # tunnels, door-key, maze:serpentine
    .venv/bin/python benchmarks/explorer_latency.py --domains tunnels --clicks 50 --cold

Each domain is launched as `explorer.app.Explorer` on an ephemeral port with its default methods (the number of
clusters chosen on dev in benchmarks/results). "ready" is construction → `wait_ready()` (models loaded or
fitted, oracle warm, cluster maps and latent views computed). With --cold the fit cache starts empty (a first
launch on a fresh machine); otherwise it is warmed by one launch first, as for a user's second launch.
A programmatic websocket client (explorer.testing.FakeClient) then sends real click messages for start/goal
pairs drawn from the domain's dev set; each goal click's server time — pick, plan with both methods, judge both
plans with the oracle, draw both walkthroughs and flush — is `last_goal_ms` (`explorer.observer.TabRecorder`).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tyro

from cigan.evaluation import evaluation_set
from cigan.protocols import check_protocol
from explorer import fitcache
from explorer.app import Explorer
from explorer.testing import click_message, connect_tab


@dataclass
class Args:
    domains: list[str] = field(default_factory=lambda: ["tunnels", "door-key", "maze:serpentine"])
    """Domains to launch."""
    clicks: int = 30
    """Start/goal pairs per domain (dev pairs)."""
    n_clusters: int | None = None
    """Clusters of the baselines (default: chosen on dev, as the explorer does)."""
    cold: bool = False
    """Start from an empty fit cache (first launch on a fresh machine)."""
    runs: Path | None = None
    """A folder of Causal InfoGAN checkpoints (then Causal InfoGAN is the left method where one matches)."""
    protocol: str | None = None
    """Planning protocol of the tab ("imagined", the explorer's default, or "data"); None keeps the default."""
    out: Path | None = None
    """Write the results as JSON here."""


def ray_to(app: Explorer, view, obs: np.ndarray):
    """A click message that lands on `obs` on the left map: from above for the top layer, from below otherwise."""
    layout = view.layout
    world = layout.to_world(0, obs)[0]
    top = layout.layer_of(obs)[0] == len(layout.layers) - 1
    origin = world + np.array([0.0, 0.0, 3.0 if top else -3.0])
    return click_message(origin, world)


def measure(domain: str, args: Args, cache_dir: Path) -> dict:
    t0 = time.perf_counter()
    app = Explorer(domain, port=0, n_clusters=args.n_clusters, cache_dir=cache_dir, runs=args.runs)
    ready_s = app.wait_ready(600)
    try:
        fc, view = connect_tab(app)
        protocol = view.state.protocol if args.protocol is None else check_protocol(args.protocol)
        for m in app.methods:  # the planners first (a saved graph loads in seconds), as a tab's first click waits
            app.registry.planner(domain, m, app.registry.get(domain, m), protocol).result(600)
        if protocol != view.state.protocol:  # as the panel's protocol dropdown does
            with view.state.lock:
                view.state.protocol = protocol
                view.refresh("protocol")
        dev = evaluation_set(app.registry.domain(domain), "dev")
        times, headlines = [], []
        for s, g in zip(dev.starts[:args.clicks], dev.goals[:args.clicks]):
            view.observer.plans_drawn.clear()
            fc.send(ray_to(app, view, s))
            fc.send(ray_to(app, view, g))
            if not view.observer.plans_drawn.wait(10):
                raise RuntimeError(f"{domain}: a goal click did not plan ({view.state.message})")
            times.append(view.observer.last_goal_ms)
            headlines += [p.headline for p in view.state.plans]
        fc.close()
    finally:
        app.stop()
    t = np.array(times)
    return {"domain": domain, "methods": app.methods, "protocol": protocol, "ready_s": ready_s,
            "launch_s": time.perf_counter() - t0,
            "cold_cache": args.cold, "clicks": len(t), "goal_ms_median": float(np.median(t)),
            "goal_ms_p90": float(np.percentile(t, 90)), "goal_ms_p95": float(np.percentile(t, 95)),
            "goal_ms_max": float(t.max()), "goal_ms": t.round(2).tolist(),
            "verdicts": {h: headlines.count(h) for h in sorted(set(headlines))}}


def process_ready(domain: str, args: Args) -> float:
    """Seconds from starting `python -m explorer` (interpreter, imports and all) to its "ready" line."""
    cmd = [sys.executable, "-m", "explorer", "--domain", domain, "--port", "0"]
    if args.n_clusters is not None:
        cmd += ["--n-clusters", str(args.n_clusters)]
    if args.runs is not None:
        cmd += ["--runs", str(args.runs)]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            cwd=Path(__file__).resolve().parents[1])
    try:
        for line in proc.stdout:
            if line.startswith("ready in"):
                return time.perf_counter() - t0
        raise RuntimeError(f"`{' '.join(cmd)}` exited without getting ready")
    finally:
        proc.terminate()
        proc.wait(10)


def main(args: Args) -> None:
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for domain in args.domains:
            cache = Path(tmp) / domain.replace(":", "-") if args.cold else fitcache.DEFAULT_DIR
            if not args.cold:  # a first launch fills the cache; the measured launch is the second one
                first = Explorer(domain, port=0, n_clusters=args.n_clusters, cache_dir=cache, runs=args.runs)
                first.wait_ready(600)
                first.stop()
            r = measure(domain, args, cache)
            if not args.cold:
                r["process_ready_s"] = process_ready(domain, args)
            results.append(r)
            proc = f", {r['process_ready_s']:.2f} s from `python -m explorer`" if "process_ready_s" in r else ""
            cache_kind = "cold" if args.cold else "warm"
            print(f"{domain:>18}: ready {r['ready_s']:.2f} s{proc} ({cache_kind} cache); goal click → "
                  f"both plans drawn: median {r['goal_ms_median']:.1f} ms, p90 {r['goal_ms_p90']:.1f} ms, "
                  f"max {r['goal_ms_max']:.1f} ms over {r['clicks']} clicks; {r['methods']}, {r['protocol']} "
                  "protocol", flush=True)
    if args.out is not None:
        args.out.write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main(tyro.cli(Args))
