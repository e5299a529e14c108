"""Graphs over real observations and the shortest routes through them (the routes decoder's searches,
`cigan.planning.routes`; the replay graph's graph, `cigan.baselines.ReplayGraph`).

`shortest_route` is one search; `RouteSearch` answers many searches in one graph, remembering them, and
`RouteSearch.routes` answers a batch of them with one Dijkstra run per source, each route exactly the one
`shortest_route` finds.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from cigan.arrays import sorted_unique

__all__ = ["LINK_PENALTY", "ROUTE_SEARCH_BALL", "RouteGraph", "RouteSearch", "one_way_dims", "route_graph",
           "shortest_route"]

LINK_PENALTY = 3.0
"""A short link between two observations costs this many times its length (a walk's move costs its length):
shortest routes hug wall corners, and a link there can clip a corner (tunnels dev: penalty 1 planned 95.25%, 3 and
10 planned 100%, 10 with longer plans)."""
ROUTE_SEARCH_BALL = 2.0
"""`shortest_route` first searches the nodes within this many times the straight-line distance, then widens the
search by this factor until the goal is in it."""


class RouteGraph(NamedTuple):
    """A graph over real observations: their positions, a KD-tree over them, and the sparse weighted edges."""

    points: np.ndarray
    """(n, d) the observations (nodes)."""
    tree: object
    """scipy.spatial.cKDTree over `points`."""
    edges: object
    """(n, n) scipy.sparse CSR matrix of directed edge weights."""
    components: np.ndarray
    """(n,) weakly connected component of each node: nodes in different components have no route."""


def one_way_dims(walks: np.ndarray) -> np.ndarray:
    """Dimensions (bool mask, (d,)) that change in only one direction over all the walks' moves, e.g. a key flag
    that is picked up and never dropped. walks: (N, T, d)."""
    d = walks.shape[-1]
    delta = np.diff(walks, axis=1).reshape(-1, d)
    return (delta > 0).any(0) != (delta < 0).any(0)


def route_graph(walks: np.ndarray, radius: float, *, member: np.ndarray | None = None,
                one_way: np.ndarray | None = None, select: np.ndarray | None = None) -> RouteGraph | None:
    """The graph over the observations of the walks (N, T, d) selected by `member` ((N, T) bool; None: all) or
    `select` (their sorted indices into walks.reshape(-1, d)): the walks' one-step moves between selected
    observations, plus links between selected observations closer than `radius` (weight LINK_PENALTY ×
    length). None if nothing is selected.

    A move is taken backwards too, unless it changes a dimension of `one_way` (default: `one_way_dims(walks)`):
    the reverse of a key pick-up would drop the key. A link that changes such a dimension is dropped. Mazes and
    tunnels have no such dimension: every move goes both ways."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n, length, d = walks.shape
    pts_all = walks.reshape(-1, d)
    one_way = one_way_dims(walks) if one_way is None else one_way
    if select is not None:  # (the routes decoder's states: no pass over all the observations per state)
        idx = np.asarray(select, dtype=np.intp)
    elif member is None:
        idx = np.arange(len(pts_all))
    else:
        idx = np.flatnonzero(np.asarray(member, dtype=bool).reshape(-1))
    if len(idx) == 0:
        return None
    pts = pts_all[idx]
    step = idx[(idx % length != length - 1)]  # one-step moves of the walks inside the selection
    after = np.minimum(np.searchsorted(idx, step + 1), len(idx) - 1)
    inside = idx[after] == step + 1
    i1, j1 = np.searchsorted(idx, step[inside]), after[inside]
    tree = cKDTree(pts)
    near = tree.query_pairs(radius, output_type="ndarray")
    moved_one_way = np.abs(pts[j1] - pts[i1])[:, one_way].max(1, initial=0.0) > 0
    near = near[~(np.abs(pts[near[:, 1]] - pts[near[:, 0]])[:, one_way].max(1, initial=0.0) > 0)]
    back = ~moved_one_way
    i = np.concatenate([i1, j1[back], near[:, 0], near[:, 1]])
    j = np.concatenate([j1, i1[back], near[:, 1], near[:, 0]])
    w = np.linalg.norm(pts[i] - pts[j], axis=1) + 1e-9
    w[len(i1) + int(back.sum()):] *= LINK_PENALTY
    edges = coo_matrix((w, (i, j)), shape=(len(idx), len(idx))).tocsr()
    return RouteGraph(pts, tree, edges, connected_components(edges, directed=True, connection="weak")[1])


def shortest_route(g: RouteGraph, src: int, dst: int) -> list[int] | None:
    """Node indices of a shortest route src → dst in `g` (both included), or None if there is none (found
    without a search when they lie in different weak components)."""
    path = _route_nodes(g, src, dst)
    return None if path is None else path.tolist()


def _route_nodes(g: RouteGraph, src: int, dst: int) -> np.ndarray | None:
    """`shortest_route` as an array of node indices."""
    if g.components[src] != g.components[dst]:
        return None
    # Dijkstra settles nodes in order of distance and, with `limit`, stops there; every edge costs at least its
    # length, so the route is at least the straight line long. Searching a ball of a few times that first, and a
    # wider one only if dst is not in it, finds the same route without settling all the graph's nodes (a click on
    # the full-data graph of 10⁵ observations: from ~23 ms to a few).
    # The widening stops as soon as a round settles no new node although the ball grew by at least the longest
    # edge: a node beyond would need a predecessor inside the new shell, so nothing more is reachable (a goal in
    # the start's weak component but not reachable from it, e.g. across a one-way key pick-up).
    limit = ROUTE_SEARCH_BALL * float(np.linalg.norm(g.points[src] - g.points[dst])) + g.edges.data.min(initial=1.0)
    settled = -1
    while True:
        now, path = _ball_search(g, src, dst, limit)
        if path is not None:
            return path
        # (the longest edge is looked up only in that rare case: not on every click's search)
        if limit == np.inf or (now == settled and limit >= 2 * float(g.edges.data.max(initial=0.0))):
            return None
        settled = now
        limit = limit * ROUTE_SEARCH_BALL if now < g.edges.shape[0] else np.inf


def _ball_search(g: RouteGraph, src: int, dst: int, limit: float) -> tuple[int, np.ndarray | None]:
    """Dijkstra from src with `limit`: (how many nodes it settles, the route to dst or None if dst is not
    settled)."""
    from scipy.sparse.csgraph import dijkstra

    dist, pred = dijkstra(g.edges, directed=True, indices=src, return_predecessors=True, limit=limit)
    if not np.isfinite(dist[dst]):
        return int(np.isfinite(dist).sum()), None
    return -1, _chain(pred, src, dst)


class RouteSearch:
    """The shortest routes of one `RouteGraph`, each found once: `route` one at a time, `routes` a batch.

    A plan's routes cross the same edges again and again (each state is entered and left at its edges' fixed
    crossings), so most (source, target) searches repeat; and a batch's searches from one source share one
    Dijkstra run."""

    def __init__(self, g: RouteGraph) -> None:
        self.g = g
        self._found: dict[tuple[int, int], np.ndarray | None] = {}
        """Routes (node indices) or None, by (source, target)."""
        self._strong: np.ndarray | None = None
        self._reached: dict[int, np.ndarray] = {}
        """The strong components reachable from a source (sorted), by source."""
        self._in_edges = None

    def route(self, src: int, dst: int) -> np.ndarray | None:
        """`shortest_route(g, src, dst)` as an array of node indices (None: no route)."""
        if (src, dst) not in self._found:
            self._found[src, dst] = _route_nodes(self.g, src, dst) if self.reaches(src, dst) else None
        return self._found[src, dst]

    def routes(self, sources: np.ndarray, targets: np.ndarray) -> list[np.ndarray | None]:
        """`route(s, t)` for each pair, searching each source's new reachable targets in one Dijkstra run."""
        sources, targets = np.asarray(sources, dtype=np.intp), np.asarray(targets, dtype=np.intp)
        new = {(int(s), int(t)) for s, t in zip(sources, targets)} - self._found.keys()
        by_source: dict[int, list[int]] = {}
        for s, t in sorted(new):  # one entry per distinct search, not per data point
            if self.reaches(s, t):
                by_source.setdefault(s, []).append(t)
            else:
                self._found[s, t] = None
        for s, ts in by_source.items():
            self._search_from(s, np.asarray(ts, dtype=np.intp))
        return [self._found[int(s), int(t)] for s, t in zip(sources, targets)]

    def reaches(self, src: int, dst: int) -> bool:
        """Whether any route src → dst exists.

        `shortest_route` answers None exactly when there is none, but in the start's weak component it finds
        that out only by widening its search until a round settles nothing new: on door-key, where the key is
        one-way, such searches settled the whole no-key half several times over (rescaled door-key, K-means
        k=64: 256 of them took 8.4 s of the dev pairs' 15 s). A breadth-first search from src (once per source,
        kept as the strong components it reaches) tells it at the cost of one pass."""
        from scipy.sparse.csgraph import breadth_first_order

        g = self.g
        if g.components[src] != g.components[dst]:
            return False
        strong = self.strong_components()
        if strong[src] == strong[dst]:
            return True
        if src not in self._reached:
            self._reached[src] = sorted_unique(strong[breadth_first_order(g.edges, src, directed=True,
                                                                          return_predecessors=False)])
        reached = self._reached[src]
        i = np.searchsorted(reached, strong[dst])
        return bool(i < len(reached) and reached[i] == strong[dst])

    def strong_components(self) -> np.ndarray:
        """The graph's strong component of each node (computed once)."""
        from scipy.sparse.csgraph import connected_components

        if self._strong is None:
            self._strong = connected_components(self.g.edges, directed=True, connection="strong")[1]
        return self._strong

    def _search_from(self, src: int, targets: np.ndarray) -> None:
        """Route src to every target (all reachable), one Dijkstra run for all of them, widened as
        `shortest_route` widens until every target is settled.

        A run with a larger limit than `shortest_route`'s settles the same nodes at the same distances first
        (the distances are minima over the same offers, whatever the order); a node's predecessor is the node
        whose offer was the minimum, so it is the same too unless two offers tie exactly, where the order of the
        settled nodes decides. So each route is checked for such a tie along it, and searched alone where there
        is one."""
        from scipy.sparse.csgraph import dijkstra

        g = self.g
        gap = np.linalg.norm(g.points[targets] - g.points[src], axis=1)
        limit = float((ROUTE_SEARCH_BALL * gap).max()) + g.edges.data.min(initial=1.0)
        left = targets
        while len(left):
            dist, pred = dijkstra(g.edges, directed=True, indices=src, return_predecessors=True, limit=limit)
            hit = np.isfinite(dist[left])
            for t in left[hit]:  # one predecessor chain per target
                path = _chain(pred, src, int(t))
                self._found[src, int(t)] = path if self._unique_offers(dist, path) else _route_nodes(g, src, int(t))
            left = left[~hit]
            if limit == np.inf:  # (reachable targets are always settled: this does not happen)
                for t in left:
                    self._found[src, int(t)] = _route_nodes(g, src, int(t))
                return
            limit = limit * ROUTE_SEARCH_BALL if np.isfinite(dist).sum() < g.edges.shape[0] else np.inf

    def _unique_offers(self, dist: np.ndarray, path: np.ndarray) -> bool:
        """Whether every node of `path` after its first has exactly one in-neighbour whose offer (its distance
        plus the edge's weight, as Dijkstra adds them) equals the node's distance."""
        if self._in_edges is None:
            self._in_edges = self.g.edges.tocsc()
        csc, nodes = self._in_edges, path[1:]
        start = csc.indptr[nodes]
        counts = csc.indptr[nodes + 1] - start
        at = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts - start, counts)
        ties = (dist[csc.indices[at]] + csc.data[at]) == np.repeat(dist[nodes], counts)
        return bool((np.bincount(np.repeat(np.arange(len(nodes)), counts), weights=ties,
                                 minlength=len(nodes)) == 1).all())


def _chain(pred: np.ndarray, src: int, dst: int) -> np.ndarray:
    """The predecessor chain src → dst (both included)."""
    path = [dst]
    while path[-1] != src:  # sequential by nature: one step per node of the route
        path.append(int(pred[path[-1]]))
    return np.asarray(path[::-1], dtype=np.intp)
