"""The replay graph: a planner that learns nothing, the bar a data-assisted method must clear (in the spirit of
Savinov et al. 2018, semi-parametric topological memory, and Eysenbach et al. 2019, search on the replay buffer).

Nodes are all the training observations; edges are the walks' one-step moves, both ways (not backwards against
a one-way dimension such as door-key's key), plus links between observations closer than `route_radius`
costing LINK_PENALTY × their length — the routes decoder's graph over one state that holds everything
(`cigan.planning.routes.route_graph`). Start and goal are snapped to their nearest observation (the abstract
state is an observation's index), Dijkstra finds the shortest route between them, and no route means "no plan".
It reads the training data at plan time, so it exists only in the "data" protocol.
"""

from __future__ import annotations

import numpy as np

from cigan.abstraction import Abstraction
from cigan.data import Dataset
from cigan.domains import PlanarDomain
from cigan.planning.routes import ROUTE_RADIUS, route_graph


class ReplayGraph(Abstraction):
    """Dijkstra over every training observation (see the module docstring).

    Args:
        domain: the planar domain.
        route_radius: links between observations closer than this.
        batch: sources per Dijkstra call (each keeps a row of distances over all observations in memory).
    """

    PLAN_PARAMS = ("batch",)
    FAMILY = "data-reference"

    def __init__(self, domain: PlanarDomain, *, route_radius: float = ROUTE_RADIUS, batch: int = 32) -> None:
        self.domain = domain
        self.route_radius = route_radius
        self.batch = batch

    def fit(self, data: Dataset) -> "ReplayGraph":
        self.route_graph_ = route_graph(np.asarray(data.trajectories, dtype=np.float64), self.route_radius)
        return self

    def encode(self, obs: np.ndarray) -> np.ndarray:
        """Index of the nearest training observation, (n,)."""
        return self.route_graph_.tree.query(np.asarray(obs, dtype=np.float64).reshape(-1, self.domain.obs_dim))[1]

    def plan(self, s_start: np.ndarray, s_goal: np.ndarray) -> list[list[int] | None]:
        """Shortest routes of observation indices, or None; one Dijkstra run per distinct start, `batch` at a time,
        none for a start whose goals all lie in other weak components."""
        from scipy.sparse.csgraph import dijkstra

        g = self.route_graph_
        sources, targets = np.asarray(s_start, dtype=int), np.asarray(s_goal, dtype=int)
        paths: list[list[int] | None] = [None] * len(sources)
        linked = g.components[sources] == g.components[targets]
        for i in np.flatnonzero(sources == targets):
            paths[i] = [int(sources[i])]
        todo = np.flatnonzero(linked & (sources != targets))
        uniq = np.unique(sources[todo])
        for lo in range(0, len(uniq), self.batch):
            chunk = uniq[lo:lo + self.batch]
            _, pred = dijkstra(g.edges, directed=True, indices=chunk, return_predecessors=True)
            row_of = {int(s): r for r, s in enumerate(chunk)}
            for i in todo[np.isin(sources[todo], chunk)]:
                row, s, t = pred[row_of[int(sources[i])]], int(sources[i]), int(targets[i])
                if row[t] < 0:
                    continue
                path = [t]
                while path[-1] != s:
                    path.append(int(row[path[-1]]))
                paths[i] = path[::-1]
        return paths

    def decode(self, paths, starts, goals) -> list[np.ndarray | None]:
        """The route's observations between the real start and goal."""
        starts, goals = np.asarray(starts, dtype=np.float64), np.asarray(goals, dtype=np.float64)
        pts = self.route_graph_.points
        return [None if p is None else np.concatenate([starts[i:i + 1], pts[p], goals[i:i + 1]])
                for i, p in enumerate(paths)]
