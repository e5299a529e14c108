"""What a tab reports as it answers, for tests and benchmarks to wait on; the tab never reads it back.

A tab starts with the silent `TabObserver`; `explorer.testing.record(view)` swaps in a `TabRecorder` (the test
helpers `open_tab` and `connect_tab` do so for the tab they return).
"""

from __future__ import annotations

import threading

import numpy as np


class TabObserver:
    """The events a tab reports (all no-ops here)."""

    def clicked(self, kind: str) -> None:
        """A scene click was handled: `kind` is what it picked ("start", "goal", ...) or "ignored" (it missed)."""

    def goal_answered(self, ms: float) -> None:
        """A goal click was picked, planned with both methods, judged, drawn and flushed in `ms` milliseconds."""

    def png_exported(self, image: np.ndarray) -> None:
        """The tab's view was rendered for a PNG download."""

    def snapshot_drawn(self) -> None:
        """A snapshot of the tab's training run was drawn on a map."""


class TabRecorder(TabObserver):
    """Keeps the latest of each event: `plans_drawn` is set at every goal answered (clear it before a click)."""

    def __init__(self) -> None:
        self.plans_drawn = threading.Event()
        self.last_goal_ms: float | None = None
        """Server time of the last goal click: pick, plan with both methods, judge, draw (milliseconds)."""
        self.last_png: np.ndarray | None = None
        self.live_draws = 0
        """How many training snapshots the tab has drawn."""
        self.clicks: list[str] = []
        """What each scene click handled since recording began picked, in order ("ignored" for a miss)."""

    def clicked(self, kind: str) -> None:
        self.clicks.append(kind)

    def goal_answered(self, ms: float) -> None:
        self.last_goal_ms = ms
        self.plans_drawn.set()

    def png_exported(self, image: np.ndarray) -> None:
        self.last_png = image

    def snapshot_drawn(self) -> None:
        self.live_draws += 1
