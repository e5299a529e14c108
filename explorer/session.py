"""Per-tab state and the click-to-plan logic, with no viser in sight.

A tab clicks a start, then a goal; the goal click plans with every compared method at once and judges each
plan with the domain's exact oracle. A click inside a wall or off the map is refused with the domain's own
message and changes nothing. Each browser tab (viser client) owns one `TabState`; `SessionStore` maps client
ids to them. Callbacks run on a thread pool, so every state has its own lock.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from cigan.abstraction import Abstraction
from cigan.domains import PlanarDomain, Verdict
from cigan.errors import CiganError
from explorer.layout import Pick


@dataclass
class MethodPlan:
    """One method's answer for the selected start and goal, with the oracle's verdict."""

    method: str
    label: str
    waypoints: np.ndarray | None
    """(m, obs_dim) from start to goal, or None ("no plan")."""
    states: list | None
    """The abstract path (state ids for discrete models), or None."""
    verdict: Verdict
    shortest: float
    """Ground-truth geodesic distance from start to goal (inf when unreachable)."""
    source: str = ""
    """Where the waypoints come from under the tab's protocol, e.g. "imagined (generated waypoints)"."""

    @property
    def headline(self) -> str:
        """`feasible`, `infeasible` or `no plan`: the first word of the verdict."""
        if self.waypoints is None:
            return "no plan"
        if not self.verdict.measured:  # recorded data: no oracle
            return "planned"
        return "feasible" if self.verdict.feasible else "infeasible"

    def text(self) -> str:
        return verdict_text(self.verdict, self.waypoints, self.shortest)


def verdict_text(verdict: Verdict, waypoints: np.ndarray | None, shortest: float) -> str:
    """The oracle's verdict in words, with the path length."""
    if waypoints is None:  # the oracle's reason already says whether "no plan" is right
        return verdict.reason + (f" (shortest path {shortest:.3f})" if np.isfinite(shortest) else "")
    hops = len(waypoints) - 1
    length = f"length {verdict.length:.3f}, {hops} hop{'s' if hops != 1 else ''}"
    if not verdict.measured:
        return f"{length} ({verdict.reason})"
    if verdict.feasible:
        ratio = f", ×{verdict.length / shortest:.2f} the shortest {shortest:.3f}" if shortest > 1e-9 else ""
        return f"feasible: {length}{ratio}"
    return f"infeasible: {verdict.reason}; {length}"


def plan_all(domain: PlanarDomain, methods: list[tuple[str, str, Abstraction]], start: np.ndarray,
             goal: np.ndarray) -> list[MethodPlan]:
    """Plan start → goal with each (method id, label, model) and judge all plans in one oracle call."""
    start = np.asarray(start, dtype=np.float64).reshape(1, -1)
    goal = np.asarray(goal, dtype=np.float64).reshape(1, -1)
    shortest = float(domain.shortest_length(start, goal)[0])
    plans, paths = [], []
    for _, _, model in methods:
        path = model.plan(model.encode(start), model.encode(goal))[0]
        plans.append(model.decode([path], start, goal)[0])
        paths.append(None if path is None else np.asarray(path).tolist())
    n = len(methods)
    verdicts = domain.check_plans(np.repeat(start, n, 0), np.repeat(goal, n, 0), plans,
                                  reachable=np.full(n, np.isfinite(shortest)))
    return [MethodPlan(m, label, None if p is None else np.asarray(p), path, v, shortest)
            for (m, label, _), p, path, v in zip(methods, plans, paths, verdicts)]


DEFAULT_PROTOCOL = "imagined"
"""A new tab's planning protocol: the model alone (Causal InfoGAN through its generator's observations, the
baselines by their centroids), as the paper plans. Every shipped 2D model plans 97.5-100% of the test pairs so
(benchmarks/results/shipped_models.md); "data" is one click away on the panel."""

ClickKind = Literal["ignored", "refused", "start", "goal"]


@dataclass
class ClickOutcome:
    kind: ClickKind
    message: str
    map_index: int | None = None


@dataclass
class TabState:
    """Everything one browser tab has chosen."""

    domain_name: str
    methods: list[str]
    """Method ids, one per map copy (left, right)."""
    epsilon: float | None = None
    """Edge threshold of the planning graphs; None: each model's own."""
    decoder: str | None = None
    """Causal InfoGAN maps: the decoder (routes, edges, generator, sequential); None: each model's own."""
    best_of_k: int = 32
    """Causal InfoGAN sampling decoders: noise samples decoded, the best by D kept."""
    protocol: str = DEFAULT_PROTOCOL
    """The planning protocol (cigan.protocols): "data" (may read the training data) or "imagined" (model only)."""
    colour_by: str = "abstract state"
    show_data: bool = False
    show_graph: bool = True
    show_cluster_map: bool = True
    show_key_layer: bool = True
    click_layer: str = "top visible layer"
    """Door-key domains: which key layer a map click lands on (see explorer.layout.CLICK_LAYERS)."""
    start: np.ndarray | None = None
    goal: np.ndarray | None = None
    plans: list[MethodPlan] = field(default_factory=list)
    message: str = "Click a start on either map."
    lock: threading.RLock = field(default_factory=threading.RLock, repr=False, compare=False)

    def clear(self) -> None:
        self.start, self.goal, self.plans = None, None, []
        self.message = "Click a start on either map."

    def click(self, domain: PlanarDomain, pick: Pick | None) -> ClickOutcome:
        """Apply a click: the first valid click sets the start, the next the goal (then plan), then a new start."""
        if pick is None:
            return ClickOutcome("ignored", self.message)
        x, y = float(pick.obs[0]), float(pick.obs[1])
        if not pick.on_map:
            self.message = f"That click ({x:.2f}, {y:.2f}) is off the map: click inside the square [-1, 1]²."
            return ClickOutcome("refused", self.message, pick.map_index)
        return self.select(domain, pick.obs, pick.map_index)

    def select(self, domain: PlanarDomain, obs: np.ndarray, map_index: int | None = None) -> ClickOutcome:
        """Take `obs` as the next start or goal (also used by latent-node clicks)."""
        what = "goal" if self.start is not None and self.goal is None else "start"
        try:
            obs = domain.check_observation(obs, what)
        except CiganError as e:
            self.message = f"Refused: {e}. Click a free spot."
            return ClickOutcome("refused", self.message, map_index)
        if what == "start":
            self.start, self.goal, self.plans = obs, None, []
            self.message = f"Start {_fmt(obs)}. Now click a goal."
            return ClickOutcome("start", self.message, map_index)
        self.goal = obs
        self.message = f"Start {_fmt(self.start)} → goal {_fmt(obs)}."
        return ClickOutcome("goal", self.message, map_index)


def _fmt(obs: np.ndarray) -> str:
    xy = f"({obs[0]:.2f}, {obs[1]:.2f}"
    return xy + (", key)" if len(obs) > 2 and obs[2] > 0 else ")")


class SessionStore:
    """client id → TabState, created on first use."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._tabs: dict[int, TabState] = {}

    def get(self, client_id: int, factory) -> TabState:
        with self._lock:
            if client_id not in self._tabs:
                self._tabs[client_id] = factory()
            return self._tabs[client_id]

    def drop(self, client_id: int) -> None:
        with self._lock:
            self._tabs.pop(client_id, None)

    def __len__(self) -> int:
        with self._lock:
            return len(self._tabs)
