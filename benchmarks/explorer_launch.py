"""Explorer launch time: from process start to "ready to click", as a new user sees it.

    .venv/bin/python benchmarks/explorer_launch.py                        # tunnels, median of 3 launches
    .venv/bin/python benchmarks/explorer_launch.py --domain door-key --repeats 5
    .venv/bin/python benchmarks/explorer_launch.py --warm-cache           # a user's second launch

Each launch spawns the README's command, `cigan explore --domain D --port P` (a free port), with an empty fit
cache (CIGAN_CACHE points at a fresh temporary folder: a fresh clone, where only what `assets/` ships is there),
and records, from just before the process is spawned:

  * http  — the first time `GET /` answers 200 (the page can load);
  * ready — the server's "ready in … s" line (default models loaded, oracle warm, cluster maps and latent views
    of both maps computed: `Explorer.wait_ready`);
  * drawn — a programmatic browser tab (explorer.testing.FakeClient, the real websocket protocol) connected as
    soon as http answers has received both maps' cluster images and both latent views' clickable nodes: the
    moment a click would be answered with two plans.

  * planned — that tab, once drawn, clicks the first dev start and goal of the domain on the left map (real click
    messages) and waits for both maps' plans to be drawn: the first answer to a click, which needs the models
    loaded (torch for a Causal InfoGAN) and their planners made.

"ready to click" is `drawn`: since 2026-12-23 the shipped models' maps are drawn from saved views
(`explorer.saved_views`) before the models load, and a click made then is answered once they have (`planned`).
The oracle's caches (`ready`) may finish after it (they only speed up the first goal click). The median of the repeats is printed, with `uptime`'s load average beside it, since timings on a
shared machine are noisy, and the explorer process's CPU time (user + system) at `drawn`, which compares two
versions more fairly when the machine is busy.
"""

from __future__ import annotations

import json
import os
import re
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tyro

from explorer.testing import FakeClient, camera_message

REPO = Path(__file__).resolve().parents[1]
CIGAN = Path(sys.executable).parent / "cigan"


@dataclass
class Args:
    domain: str = "tunnels"
    """Domain to open (the README's first command opens tunnels)."""
    repeats: int = 3
    """Launches; the median is reported."""
    warm_cache: bool = False
    """Keep one fit cache across launches (a second launch) instead of an empty one each time."""
    timeout: float = 120.0
    """Give up on a launch after this many seconds."""
    out: Path | None = None
    """Write the results as JSON here."""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def load() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()
    except OSError:
        return "load unknown"


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far (Linux /proc; NaN elsewhere): less sensitive to the machine's
    load than wall time, so it compares two versions fairly on a shared machine."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return float("nan")


def drawn_names(domain: str) -> set[str]:
    layers = 2 if "door-key" in domain else 1
    names = {f"/map{i}/layer{li}/clusters" for i in range(2) for li in range(layers)}
    return names | {f"/latent{i}/nodes" for i in range(2)}


def first_clicks(domain_name: str) -> list:
    """Click messages on the left map for the domain's first dev start and goal (as explorer_latency.ray_to)."""
    from cigan.evaluation import evaluation_set
    from explorer.layout import MapLayout
    from explorer.registry import ModelRegistry
    from explorer.testing import click_message

    registry = ModelRegistry(cache_dir=None, extra_domains=[domain_name])
    domain = registry.domain(domain_name)
    layout = MapLayout(domain)
    dev = evaluation_set(domain, "dev")
    msgs = []
    for obs in (dev.starts[0], dev.goals[0]):
        world = layout.to_world(0, obs)[0]
        top = layout.layer_of(obs)[0] == len(layout.layers) - 1
        msgs.append(click_message(world + np.array([0.0, 0.0, 3.0 if top else -3.0]), world))
    registry.close()
    return msgs


PLANNED = {"/map0/plan/path", "/map1/plan/path"}
"""The scene nodes of both maps' drawn plans (explorer.scene.draw_plan)."""


def launch_once(args: Args, cache: Path, clicks: list) -> dict:
    port = free_port()
    env = dict(os.environ, CIGAN_CACHE=str(cache), PYTHONUNBUFFERED="1")
    t0 = time.perf_counter()
    proc = subprocess.Popen([str(CIGAN), "explore", "--domain", args.domain, "--port", str(port)], cwd=REPO,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    times: dict[str, float] = {}
    lines: list[str] = []

    def read() -> None:
        for line in proc.stdout:
            lines.append(line.rstrip())
            if "ready in" in line and "ready" not in times:
                times["ready"] = time.perf_counter() - t0
                m = re.search(r"ready in ([\d.]+) s", line)
                if m:
                    times["ready_reported"] = float(m.group(1))
    threading.Thread(target=read, daemon=True).start()
    deadline = t0 + args.timeout
    client = None
    try:
        while "http" not in times:
            if proc.poll() is not None or time.perf_counter() > deadline:
                raise RuntimeError(f"the explorer did not answer HTTP: {lines[-5:]}")
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=1.0) as r:
                    if r.status == 200:
                        times["http"] = time.perf_counter() - t0
            except OSError:
                time.sleep(0.02)
        client = FakeClient(port)
        client.send(camera_message())
        want = drawn_names(args.domain)
        seen: set[str] = set()
        n = 0
        while not want <= seen:
            if proc.poll() is not None or time.perf_counter() > deadline:
                raise RuntimeError(f"the tab was not drawn: missing {sorted(want - seen)}; {lines[-5:]}")
            msgs = client.received
            for m in msgs[n:]:
                name = m.get("name")
                if name in want:
                    seen.add(name)
            n = len(msgs)
            time.sleep(0.01)
        times["drawn"] = time.perf_counter() - t0
        times["cpu_at_drawn"] = cpu_seconds(proc.pid)
        for c in clicks:
            client.send(c)
        seen = set()
        while not PLANNED <= seen:
            if proc.poll() is not None or time.perf_counter() > deadline:
                raise RuntimeError(f"the first click was not planned: missing {sorted(PLANNED - seen)}; {lines[-5:]}")
            msgs = client.received
            for m in msgs[n:]:
                if m.get("name") in PLANNED:
                    seen.add(m.get("name"))
            n = len(msgs)
            time.sleep(0.01)
        times["planned"] = time.perf_counter() - t0
        while "ready" not in times and time.perf_counter() < deadline:
            time.sleep(0.01)
        times["lines"] = [l for l in lines if l.strip()][:6]
        return times
    finally:
        if client is not None:
            client.close()
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()


def main(args: Args) -> dict:
    runs = []
    clicks = first_clicks(args.domain)  # before any launch: the benchmark's own imports stay out of the timing
    with tempfile.TemporaryDirectory(prefix="cigan-launch-") as tmp:
        for r in range(args.repeats):
            cache = Path(tmp) / ("cache" if args.warm_cache else f"cache{r}")
            t = launch_once(args, cache, clicks)
            runs.append(t)
            print(f"launch {r + 1}: http {t['http']:.2f} s, ready {t.get('ready', float('nan')):.2f} s, "
                  f"drawn {t['drawn']:.2f} s (CPU {t['cpu_at_drawn']:.2f} s), first click planned "
                  f"{t['planned']:.2f} s", flush=True)
    med = {k: statistics.median(t[k] for t in runs if k in t)
           for k in ("http", "ready", "drawn", "cpu_at_drawn", "planned")}
    result = {"domain": args.domain, "repeats": args.repeats, "warm_cache": args.warm_cache, "median_s": med,
              "runs": [{k: v for k, v in t.items() if k != "lines"} for t in runs], "load": load(),
              "output": runs[-1].get("lines", [])}
    print(f"{args.domain}: median of {args.repeats} — http {med['http']:.2f} s, ready {med['ready']:.2f} s, "
          f"ready to click (both maps drawn in a tab) {med['drawn']:.2f} s, explorer CPU time by then "
          f"{med['cpu_at_drawn']:.2f} s, first click planned {med['planned']:.2f} s   [{result['load']}]")
    if args.out is not None:
        args.out.write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    main(tyro.cli(Args))
