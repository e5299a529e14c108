"""The explorer under load (issue 11, item 5): 20 simultaneous tabs on 127.0.0.1 click starts and goals for 20 s or more (until the slow tab is done)
(at most 200 clicks each) through viser's real websocket protocol, while a tab trains a Causal InfoGAN, a tab plans
in the other protocol than the default, a tab's goal waits for a slow planner refit and clicks 34 more times meanwhile (more than viser's 32 callback threads), and three
tabs drop their connection mid-plan. Every click is answered, no tab sees another's state, the other tabs are
answered while the slow tab waits, and a fresh tab is answered after the drops.

The driver is benchmarks/explorer_load.py (run it by hand for longer or bigger loads); its README numbers are
20 tabs for 60 s.
"""

from __future__ import annotations

import logging
import math
import time

import pytest
from benchmark_modules import load_benchmark

# the dropped tabs' plans finish drawing into closed connections (harmless; as in test_explorer)
pytestmark = pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")

CLIENTS = 20


def test_twenty_tabs_clicking_with_slow_work_and_drops(caplog, capfd, one_torch_thread, monkeypatch):
    bench = load_benchmark("explorer_load")
    # The slow tab's planner (temporal K-means' routes refit) takes 1–16 s by the machine's load; at 1.3 s on a
    # quiet machine too few of the other tabs' clicks fell inside its window for the check below to mean anything.
    # At least 4 s more (sleeping, so the refit's own CPU work still competes with the other tabs) makes the window
    # long enough on any machine.
    from explorer import planners

    built = planners._routes_built

    def slow_routes_built(model):
        time.sleep(4.0)
        return built(model)

    monkeypatch.setattr(planners, "_routes_built", slow_routes_built)
    caplog.set_level(logging.WARNING, logger="explorer")
    r = bench.run(bench.Args(clients=CLIENTS, seconds=20.0, max_clicks=200, think=0.5, answer_timeout=30.0,
                             impatient=34, drop=3, imagined_nodes=600))
    summary = bench.summary(r)
    with capfd.disabled():  # the numbers, in the test log
        print(f"\n{summary}\n  ready {r['ready_s']:.1f} s, planners {r['planners_ready_s']:.1f} s, tabs connected {r['connected_s']:.1f} s, clicking "
              f"{r['clicking_s']:.1f} s")

    # every click of the clicking tabs is answered, each with its own status line (and a verdict for a goal)
    assert r["lost"] == [], summary
    assert r["answered"] == r["clicks"] >= 5 * CLIENTS, summary
    assert r["other_protocol_clicks"]["answered"] == r["other_protocol_clicks"]["clicks"] > 0, summary
    # per-tab state is isolated: status lines, scene messages and the server's start/goal are each tab's own
    assert r["problems"] == [], summary
    for kind in ("latency_all", "latency_start", "latency_goal"):
        assert math.isfinite(r[kind]["p50_ms"]) and math.isfinite(r[kind]["p95_ms"]), summary
    # long work never blocks other tabs: while the slow tab's goal waited (seconds), the other tabs were answered
    assert r["slow_goal_ms"] is not None and r["slow_goal_ms"] > 1000, summary
    window = r["slow_window"]
    assert window["answered"] >= CLIENTS and window["max_ms"] < r["slow_goal_ms"], summary
    # the slow tab's own 34 impatient clicks were applied in order: it ends on its last one
    assert r["slow_last_click_answered"] and r["slow_final_state_is_last_click"], summary
    assert r["training"]["status"] == "stopped" and r["training"]["error"] is None, summary
    # tabs that disconnected mid-plan are gone, and a fresh tab is answered afterwards
    assert len(r["drops"]) == 3 and all(d["tab_dropped"] for d in r["drops"]), summary
    assert r["drops"][0]["mid_plan"], summary
    assert all(ms is not None for ms in r["fresh_after_drops_ms"]), summary
    assert r["tabs_open_at_end"] == CLIENTS + 4, summary  # + trainer, other protocol, slow planner, fresh
    # nothing failed on the server
    assert not [rec for rec in caplog.records if rec.levelno >= logging.ERROR], caplog.text
    assert "Traceback" not in capfd.readouterr().err
