"""Explorer under load: many simultaneous tabs on 127.0.0.1 clicking starts and goals, while other tabs do slow
work and some disconnect mid-plan.

    .venv/bin/python benchmarks/explorer_load.py                         # 20 tabs for 60 s (the README's numbers)
    .venv/bin/python benchmarks/explorer_load.py --clients 50 --seconds 600 --out load.json

The explorer (`explorer.app.Explorer`) is launched in this process on the shipped default models of the domain
(tunnels: the shipped Causal InfoGAN beside K-means, the default protocol), bound to 127.0.0.1 on a free port; nothing
else is ever contacted. Each tab is a raw websocket client (`explorer.testing.FakeClient`, viser's own protocol)
that sends scene clicks (`ScenePointerMessage`) as a browser does: a start, then a goal, at random free points of
either map (once the default models and their planners are ready), waiting for each click's answer and then `--think` seconds (random, mean) before the next, until
`--seconds` pass or it made `--max-clicks`. A click is answered when its tab receives the status line naming
exactly the point clicked ("Start (x, y). Now click a goal." / "Start … → goal (x, y).") and, for a goal, the
results panel with a verdict. Latency is the client's: from sending the click to that message arriving.

Checked for every tab (`isolated`): every status line naming a point names one this tab clicked, every scene
message it receives is for its own client (viser's `owner`) or the shared scene, and after each answer the
server's state of this tab holds exactly its own start and goal.

With `--slow` (default) three more tabs do slow things meanwhile: one trains a Causal InfoGAN from the panel
(stopped at the end), one switches to the other planning protocol than the default (its planners are made in the
background) and clicks there, and one switches to the data protocol and puts temporal K-means on its right map,
whose routes planner is a refit of several seconds that its goal click waits for; that tab then clicks `--impatient` more times while it waits (more than viser's 32 callback
threads). `slow_window` reports how many of the other tabs' clicks were answered while that goal was pending.
`--drop` tabs each click a start and a goal and then drop their connection without a closing handshake (the
first one while its goal waits for the same slow planner, so certainly mid-plan); then a fresh tab connects and
must be answered.
"""

from __future__ import annotations

import json
import os
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tyro
from viser import _messages

from explorer.app import Explorer
from explorer.session import DEFAULT_PROTOCOL, _fmt
from explorer.testing import click_message, open_tab

VERDICT_WORDS = ("feasible", "no plan")
"""A goal's results panel names a verdict for at least one map ("feasible" also matches "infeasible")."""


@dataclass
class Args:
    clients: int = 20
    """Tabs clicking starts and goals."""
    seconds: float = 60.0
    """How long they click."""
    max_clicks: int = 1000
    """Clicks per tab at most."""
    think: float = 0.5
    """Mean seconds a tab waits after an answer before its next click (uniform in 0 … 2× this)."""
    warmup: float = 10.0
    """`latency_after_warmup` counts the clicks sent after this many seconds (the first clicks also fill the
    planners' lazily built route caches, shared by every tab)."""
    answer_timeout: float = 60.0
    """A click not answered within this many seconds counts as lost (the tab goes on)."""
    slow: bool = True
    """Add the three slow tabs (training, the other protocol, a planner refit with impatient clicks)."""
    impatient: int = 40
    """Extra clicks the slow-planner tab sends while its goal waits."""
    drop: int = 3
    """Tabs that disconnect mid-plan."""
    imagined_nodes: int | None = None
    """Nodes of the imagined protocol's hallucinated graph (None: the library's default; the test uses fewer)."""
    domain: str = "tunnels"
    seed: int = 0
    out: Path | None = None
    """Write the results as JSON here."""


def percentiles(ms: list[float]) -> dict:
    if not ms:
        return {"n": 0}
    a = np.asarray(ms)
    return {"n": len(a), "p50_ms": float(np.percentile(a, 50)), "p95_ms": float(np.percentile(a, 95)),
            "max_ms": float(a.max())}


@dataclass
class Click:
    kind: str
    """"start" or "goal"."""
    obs: np.ndarray
    sent: float
    answered: float | None = None
    """perf_counter of the answer's arrival (None: lost)."""

    @property
    def ms(self) -> float | None:
        return None if self.answered is None else 1000 * (self.answered - self.sent)


class Tab:
    """One simulated browser tab: its client, its server-side view (for the state checks) and its clicks."""

    def __init__(self, app: Explorer, name: str) -> None:
        self.app, self.name = app, name
        self.client, self.view = open_tab(app, timeout=60.0)
        if not wait_until(lambda: self.view.loaded, 60):  # a user clicks a drawn map
            raise TimeoutError(f"{name}: its maps were not drawn within 60 s")
        self.client_id = self.view.client.client_id
        self.status_uuid = self.view.panel.status._impl.uuid
        self.results_uuid = self.view.panel.results._impl.uuid
        self.clicks: list[Click] = []
        self.expected: set[str] = set()
        """Every status line this tab's clicks may produce."""
        self.start: np.ndarray | None = None
        self.problems: list[str] = []

    def ray(self, obs: np.ndarray, map_index: int):
        world = self.view.layout.to_world(map_index, obs)[0]
        return click_message(world + np.array([0.0, 0.0, 3.0]), world)

    def text(self, kind: str, obs: np.ndarray) -> str:
        return (f"Start {_fmt(obs)}. Now click a goal." if kind == "start" else
                f"Start {_fmt(self.start)} → goal {_fmt(obs)}.")

    def send(self, obs: np.ndarray, map_index: int = 0) -> tuple[Click, str, int]:
        """Send a click (the next start or goal) without waiting; returns it, its expected status and the index
        of the first message that can answer it."""
        kind = "goal" if self.clicks and self.clicks[-1].kind == "start" else "start"
        if kind == "start":
            self.start = np.asarray(obs, dtype=np.float64)
        expected = self.text(kind, obs)
        self.expected.add(expected)
        first = len(self.client.received)
        c = Click(kind, np.asarray(obs, dtype=np.float64), time.perf_counter())
        self.client.send(self.ray(obs, map_index))
        self.clicks.append(c)
        return c, expected, first

    def answer(self, c: Click, expected: str, first: int) -> int | None:
        """Index of the message answering `c` (its status line; for a goal with a verdict in the results), or
        None."""
        msgs, status_at, verdict = self.client.received, None, c.kind == "start"
        for j in range(first, len(msgs)):
            m = msgs[j]
            if m.get("type") != "GuiUpdateMessage":
                continue
            text = m["updates"].get("_markdown")
            if m.get("uuid") == self.status_uuid and text == expected:
                status_at = j
            elif m.get("uuid") == self.results_uuid and text and any(w in text for w in VERDICT_WORDS):
                verdict = True
            if status_at is not None and verdict:
                return status_at
        return None

    def wait(self, c: Click, expected: str, first: int, timeout: float) -> bool:
        found: list[int] = []

        def done() -> bool:
            j = self.answer(c, expected, first)
            if j is not None:
                found.append(j)
            return j is not None or self.client.closed
        self.client.wait_for(done, timeout)
        if not found:
            return False
        c.answered = self.client.arrived[found[0]]
        return True

    def click(self, obs: np.ndarray, map_index: int, timeout: float) -> Click:
        c, expected, first = self.send(obs, map_index)
        if self.wait(c, expected, first, timeout):
            self.check_state(c)
        return c

    def check_state(self, c: Click) -> None:
        """The server's state of this tab holds exactly this tab's own start (and goal)."""
        s = self.view.state
        with s.lock:
            start, goal = s.start, s.goal
        ok = start is not None and np.allclose(start, self.start, atol=1e-6)
        if c.kind == "goal":
            ok = ok and goal is not None and np.allclose(goal, c.obs, atol=1e-6)
        if not ok:
            self.problems.append(f"{self.name}: after its {c.kind} click the server holds start {start}, goal {goal}")

    def check_isolation(self) -> None:
        """Nothing this tab received came from another tab's clicks or scene."""
        own = str(self.client_id)
        for m in list(self.client.received):
            owner = m.get("owner")
            if owner not in (None, "", own):  # "": the shared scene
                self.problems.append(f"{self.name} received a {m.get('type')} for client {owner}")
                break
            if m.get("type") == "GuiUpdateMessage" and m.get("uuid") == self.status_uuid:
                text = m["updates"].get("_markdown", "")
                if "Start (" in text and text not in self.expected:
                    self.problems.append(f"{self.name} was shown a status it did not cause: {text!r}")
                    break


def clicker(tab: Tab, args: Args, rng: np.random.Generator, stop: threading.Event) -> None:
    domain = tab.view.domain
    stop.wait(rng.uniform(0.0, 2.0 * args.think))  # tabs do not all click at the same instant
    while not stop.is_set() and len(tab.clicks) < args.max_clicks:
        obs = domain.sample_starts(1, rng)[0]
        c = tab.click(obs, int(rng.integers(2)), args.answer_timeout)
        if c.answered is None and tab.client.closed:
            return
        stop.wait(rng.uniform(0.0, 2.0 * args.think))


def wait_until(predicate, timeout: float) -> bool:
    deadline = time.time() + timeout
    while not predicate():
        if time.time() > deadline:
            return False
        time.sleep(0.05)
    return True


def gui(tab: Tab, handle, value) -> None:
    tab.client.send(_messages.GuiUpdateMessage(handle._impl.uuid, {"value": value}))


OTHER_PROTOCOL = "data" if DEFAULT_PROTOCOL == "imagined" else "imagined"
"""The protocol the switching tab changes to."""


def use_data_protocol(tab: Tab) -> bool:
    """Switch the tab to the data protocol (where temporal K-means plans by routes, the slow refit); False and a
    problem noted if it never gets there."""
    if tab.view.state.protocol != "data":
        gui(tab, tab.view.panel.protocol, "data")
    if wait_until(lambda: tab.view.state.protocol == "data", 30):
        return True
    tab.problems.append(f"{tab.name}: never switched to the data protocol")
    return False


def slow_planner_tab(app: Explorer, args: Args, rng: np.random.Generator, out: dict, on_goal_sent) -> None:
    """Temporal K-means on the right map: its routes planner is a refit the goal click waits for; meanwhile the
    tab clicks `args.impatient` more times. The goal's answer is timed on the server (`plans_drawn`): the status
    line it sends is replaced by the next queued click's within viser's message window."""
    tab = out["tab"] = Tab(app, "slow-planner")
    view = tab.view
    if not use_data_protocol(tab):
        return
    gui(tab, view.panel.methods[1], "temporal-kmeans")
    if not wait_until(lambda: view.panes[1].views is not None and view.state.methods[1] == "temporal-kmeans", 60):
        tab.problems.append("slow-planner: temporal K-means never loaded")
        return
    domain = view.domain
    tab.click(domain.sample_starts(1, rng)[0], 0, args.answer_timeout)
    view.observer.plans_drawn.clear()
    goal, _, _ = tab.send(domain.sample_starts(1, rng)[0], 1)
    out["goal_sent"] = goal.sent
    drawn: list[float] = []

    def watch() -> None:
        if view.observer.plans_drawn.wait(args.answer_timeout + 120):
            drawn.append(time.perf_counter())
    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    on_goal_sent()
    last = (goal, None, None)
    for _ in range(args.impatient):  # clicks while the goal waits, not waiting for their answers
        last = tab.send(domain.sample_starts(1, rng)[0], int(rng.integers(2)))
        time.sleep(0.02)
    watcher.join(args.answer_timeout + 120)
    out["goal_ms"] = 1000 * (drawn[0] - goal.sent) if drawn else None
    if last[1] is not None and tab.wait(*last, args.answer_timeout):  # the tab ends on its last click
        out["busy_s"] = last[0].answered - goal.sent
        tab.check_state(last[0])
    out["last_click_answered"] = last[0].answered is not None


def dropper(app: Explorer, args: Args, rng: np.random.Generator, slow: bool, out: list) -> None:
    """Click a start and a goal, then drop the connection without waiting for the plan."""
    tab = Tab(app, f"drop-{len(out)}")
    if slow and use_data_protocol(tab):  # the goal waits for the same slow planner: certainly mid-plan
        gui(tab, tab.view.panel.methods[1], "temporal-kmeans")
        wait_until(lambda: tab.view.panes[1].views is not None, 60)
    domain = tab.view.domain
    tab.click(domain.sample_starts(1, rng)[0], 0, args.answer_timeout)
    tab.send(domain.sample_starts(1, rng)[0], 1)
    time.sleep(0.005 if not slow else 0.3)
    mid_plan = not tab.view.observer.plans_drawn.is_set()
    tab.client.abort()
    gone = wait_until(lambda: tab.client_id not in app.tabs, 30)
    out.append({"slow": slow, "mid_plan": mid_plan, "tab_dropped": gone, "view": tab.view})


def run(args: Args) -> dict:
    rng = np.random.default_rng(args.seed)
    with tempfile.TemporaryDirectory() as runs:
        t0 = time.perf_counter()
        app = Explorer(args.domain, port=0, runs=Path(runs))  # 127.0.0.1 only (the default host)
        if args.imagined_nodes is not None:
            app.registry.imagined_options = {"n_nodes": args.imagined_nodes}
        try:
            ready_s = app.wait_ready(300)
            for m in app.methods:  # the default planners (K-means' routes decoder: ~1 s alone, more under load)
                model = app.registry.get(args.domain, m)
                app.registry.planner(args.domain, m, model, DEFAULT_PROTOCOL).result(300)
            planners_ready_s = time.perf_counter() - t0
            r = _run(app, args, rng, ready_s, t0)
            r["planners_ready_s"] = planners_ready_s
            return r
        finally:
            app.stop()


def _run(app: Explorer, args: Args, rng: np.random.Generator, ready_s: float, t0: float) -> dict:
    tabs = [Tab(app, f"tab-{k}") for k in range(args.clients)]
    connected_s = time.perf_counter() - t0
    stop = threading.Event()
    threads = [threading.Thread(target=clicker, args=(t, args, np.random.default_rng([args.seed, k]), stop),
                                daemon=True) for k, t in enumerate(tabs)]
    t_start = time.perf_counter()
    for th in threads:
        th.start()
    slow: dict = {}
    drops: list[dict] = []
    extra: list[threading.Thread] = []
    trainer = switched = None
    goal_sent = threading.Event()
    if args.slow:
        time.sleep(min(2.0, args.seconds / 10))
        extra.append(threading.Thread(target=slow_planner_tab, daemon=True,
                                      args=(app, args, np.random.default_rng([args.seed, 1001]), slow, goal_sent.set)))
        extra[-1].start()
        trainer = Tab(app, "trainer")
        gui(trainer, trainer.view.panel.train_iterations, 100_000)
        gui(trainer, trainer.view.panel.train_start, True)
        switched = Tab(app, f"{OTHER_PROTOCOL}-protocol")
        gui(switched, switched.view.panel.protocol, OTHER_PROTOCOL)
        extra.append(threading.Thread(target=clicker, args=(switched, args, np.random.default_rng([args.seed, 1000]),
                                                            stop), daemon=True))
        extra[-1].start()
        if args.drop:
            goal_sent.wait(120)
    for k in range(args.drop):  # one after another, while the others click
        dropper(app, args, np.random.default_rng([args.seed, 2000 + k]), args.slow and k == 0, drops)
    fresh = None
    if args.drop:
        fresh = Tab(app, "fresh")
        domain = fresh.view.domain
        fresh.clicks_after_drop = [fresh.click(domain.sample_starts(1, rng)[0], 0, args.answer_timeout),
                                   fresh.click(domain.sample_starts(1, rng)[0], 1, args.answer_timeout)]
    stop.wait(max(0.0, args.seconds - (time.perf_counter() - t_start)))
    stop.set()
    for th in threads + extra:
        th.join(args.answer_timeout + 90)
    clicking_s = time.perf_counter() - t_start
    job = None if trainer is None else trainer.view.training.job
    if job is not None:
        gui(trainer, trainer.view.panel.train_stop, True)
        job.done.wait(120)  # then the tab loads the saved model: let it, torch must not be mid-call at exit
        wait_until(lambda: trainer.view.state.methods[0] == job.method and trainer.view.panes[0].views is not None, 60)

    everyone = tabs + [t for t in (switched, slow.get("tab"), fresh) if t is not None]
    for t in everyone:
        t.check_isolation()
    clicks = [c for t in tabs for c in t.clicks]
    answered = [c for c in clicks if c.answered is not None]
    window = None
    if "goal_sent" in slow and slow.get("goal_ms") is not None:
        lo, hi = slow["goal_sent"], slow["goal_sent"] + slow["goal_ms"] / 1000
        inside = [c for c in answered if lo <= c.sent and c.answered <= hi]
        window = {"seconds": hi - lo, "answered": len(inside), **percentiles([c.ms for c in inside])}
    st = slow.get("tab")
    result = {
        "domain": args.domain, "methods": app.methods, "clients": args.clients, "seconds": args.seconds,
        "think_s": args.think, "impatient": args.impatient, "warmup_s": args.warmup, "ready_s": ready_s, "connected_s": connected_s, "clicking_s": clicking_s,
        "cpus": os.cpu_count(), "load_average": os.getloadavg(),
        "clicks": len(clicks), "answered": len(answered),
        "lost": [f"{t.name}: {c.kind} at {c.obs.round(3).tolist()}" for t in tabs for c in t.clicks
                 if c.answered is None],
        "latency_all": percentiles([c.ms for c in answered]),
        "latency_start": percentiles([c.ms for c in answered if c.kind == "start"]),
        "latency_goal": percentiles([c.ms for c in answered if c.kind == "goal"]),
        "latency_after_warmup": percentiles([c.ms for c in answered if c.sent - t_start >= args.warmup]),
        "problems": [p for t in everyone for p in t.problems],
        "slow_window": window,
        "slow_goal_ms": slow.get("goal_ms"),
        "slow_busy_s": slow.get("busy_s"),
        "slow_last_click_answered": slow.get("last_click_answered"),
        "slow_final_state_is_last_click": None if st is None else _ends_on_last_click(st),
        "other_protocol_clicks": None if switched is None else {
            "protocol": OTHER_PROTOCOL, "clicks": len(switched.clicks),
            "answered": sum(c.answered is not None for c in switched.clicks)},
        "training": None if job is None else {"status": job.status, "iterations": job.iteration,
                                              "snapshots": job.n_snapshots, "error": job.error},
        "drops": [{k: v for k, v in d.items() if k != "view"} for d in drops],
        "fresh_after_drops_ms": None if fresh is None else [c.ms for c in fresh.clicks_after_drop],
        "tabs_open_at_end": len(app.tabs),
        "timeline": [(t.name, c.kind, round(c.sent - t_start, 3), None if c.ms is None else round(c.ms, 1))
                     for t in everyone for c in t.clicks],
    }
    for t in everyone + [x for x in (trainer,) if x is not None]:
        t.client.close()
    return result


def _ends_on_last_click(tab: Tab) -> bool:
    """The slow tab's server state is its last click's (start, or start and goal)."""
    s, last = tab.view.state, tab.clicks[-1]
    with s.lock:
        if last.kind == "start":
            return s.start is not None and np.allclose(s.start, last.obs, atol=1e-6) and s.goal is None
        return s.goal is not None and np.allclose(s.goal, last.obs, atol=1e-6)


def summary(r: dict) -> str:
    a, g, s, w0 = r["latency_all"], r["latency_goal"], r["latency_start"], r["latency_after_warmup"]
    lines = [f"{r['clients']} tabs on {r['domain']} ({', '.join(r['methods'])}), {r['clicking_s']:.0f} s of clicks, "
             f"think {r['think_s']} s, {r['cpus']} CPUs, load average {r['load_average'][0]:.1f}: "
             f"{r['answered']} of {r['clicks']} clicks answered",
             f"  latency p50 / p95 / max: all {a.get('p50_ms', 0):.0f} / {a.get('p95_ms', 0):.0f} / "
             f"{a.get('max_ms', 0):.0f} ms; goal {g.get('p50_ms', 0):.0f} / {g.get('p95_ms', 0):.0f} ms; "
             f"start {s.get('p50_ms', 0):.0f} / {s.get('p95_ms', 0):.0f} ms; after the first {r['warmup_s']:g} s "
             f"{w0.get('p50_ms', 0):.0f} / {w0.get('p95_ms', 0):.0f} ms"]
    if r["slow_window"]:
        w = r["slow_window"]
        lines.append(f"  slow planner: its goal took {r['slow_goal_ms'] / 1000:.1f} s; meanwhile {w['answered']} "
                     f"clicks of other tabs answered (p95 {w.get('p95_ms', 0):.0f} ms); its {r['impatient']} "
                     f"impatient clicks done after {r['slow_busy_s'] or float('nan'):.1f} s, the tab on its last: "
                     f"{r['slow_final_state_is_last_click']}; training: {r['training']}")
    if r["drops"]:
        lines.append(f"  {len(r['drops'])} tabs dropped ({sum(d['mid_plan'] for d in r['drops'])} mid-plan); a fresh "
                     f"tab then answered in {', '.join(f'{ms:.0f}' for ms in r['fresh_after_drops_ms'] if ms)} ms")
    if r["problems"] or r["lost"]:
        lines.append(f"  PROBLEMS: {r['problems'][:5]} lost: {r['lost'][:5]}")
    return "\n".join(lines)


def main(args: Args) -> dict:
    r = run(args)
    print(summary(r), flush=True)
    if args.out is not None:
        args.out.write_text(json.dumps(r, indent=1, default=float) + "\n")
    return r


if __name__ == "__main__":
    main(tyro.cli(Args))
