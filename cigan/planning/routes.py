"""The routes decoder: a discrete state path, a start and a goal → waypoints through real training observations.

Any abstraction that labels the training observations with discrete states can use it (Causal InfoGAN, the
clustering baselines; with a single state it is the replay graph, `cigan.baselines.ReplayGraph`):
  * each planned edge s → s' is crossed by one real one-step move of the walks from s into s' (`crossing_moves`); where
    no walk makes that move in one step, by the means of the training pairs (o, o') labelled (s, s'), else by the
    states' mean observations;
  * inside each state, from where the plan enters it to where it leaves, a route through that state's real
    observations: Dijkstra over the walks' one-step moves (wall-free by construction of the data) plus links
    between observations closer than `route_radius`, which cost LINK_PENALTY × their length (`route_graph`).
States are not convex (on tunnels one wraps round the end of a thin wall), so a straight hop from a state's entry
to its exit can cross a wall; a route through the real observations does not.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Callable, NamedTuple

import numpy as np

from cigan.errors import CiganError

LINK_PENALTY = 3.0
"""A short link between two observations costs this many times its length (a walk's move costs its length):
shortest routes hug wall corners, and a link there can clip a corner (tunnels dev: penalty 1 planned 95.25%, 3 and
10 planned 100%, 10 with longer plans)."""
ROUTE_RADIUS = 0.005
"""Links join observations closer than this; it must stay well below the thinnest wall (0.02). Tunnels dev:
0.005 planned 99.25%, 0.01 92.0% (links cut wall corners), 0.003 96.75% (routes broke up)."""

ROUTE_SEARCH_BALL = 2.0
"""`shortest_route` first searches the nodes within this many times the straight-line distance, then widens the
search by this factor until the goal is in it."""

__all__ = ["LINK_PENALTY", "ROUTE_RADIUS", "RouteGraph", "RouteTables", "RoutesDecoder", "crossing_moves", "shortest_route",
           "one_way_dims", "route_graph"]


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
                one_way: np.ndarray | None = None) -> RouteGraph | None:
    """The graph over the observations of the walks (N, T, d) selected by `member` ((N, T) bool; None: all):
    the walks' one-step moves between selected observations, plus links between selected observations closer
    than `radius` (weight LINK_PENALTY × length). None if nothing is selected.

    A move is taken backwards too, unless it changes a dimension of `one_way` (default: `one_way_dims(walks)`):
    the reverse of a key pick-up would drop the key. A link that changes such a dimension is dropped. Mazes and
    tunnels have no such dimension: every move goes both ways."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n, length, d = walks.shape
    pts_all = walks.reshape(-1, d)
    member = np.ones(len(pts_all), dtype=bool) if member is None else np.asarray(member, dtype=bool).reshape(-1)
    one_way = one_way_dims(walks) if one_way is None else one_way
    idx = np.flatnonzero(member)
    if len(idx) == 0:
        return None
    pts = pts_all[idx]
    local = np.full(len(member), -1)
    local[idx] = np.arange(len(idx))
    step = idx[(idx % length != length - 1)]  # one-step moves of the walks inside the selection
    step = step[member[np.minimum(step + 1, len(member) - 1)]]
    i1, j1 = local[step], local[step + 1]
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
    path = _shortest_route_nodes(g, src, dst)
    return None if path is None else path.tolist()


def _shortest_route_nodes(g: RouteGraph, src: int, dst: int) -> np.ndarray | None:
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
    path = [dst]
    while path[-1] != src:  # the predecessor chain is sequential: one step per node of the route
        path.append(int(pred[path[-1]]))
    return -1, np.asarray(path[::-1], dtype=np.intp)


def crossing_moves(labels: np.ndarray, walks: np.ndarray, n_states: int) -> tuple[np.ndarray, np.ndarray]:
    """For every edge s → s', one real one-step move of the walks that leaves s into s': the one whose start is
    nearest the mean start of all such moves. Returns (S, S, d) exits and entries, NaN where no walk crosses.

    Why not the means themselves: the mean of points on both sides of a thin wall can lie inside it (on a maze
    seed every failing plan was such a hop into a wall). A real move is wall-free."""
    length, d = walks.shape[1], walks.shape[2]
    labels, obs = np.asarray(labels).reshape(-1), walks.reshape(-1, d)
    i = np.flatnonzero((np.arange(len(labels)) % length != length - 1))
    i = i[labels[i] != labels[i + 1]]
    a, b = labels[i], labels[i + 1]
    exits, entries = np.full((n_states, n_states, d), np.nan), np.full((n_states, n_states, d), np.nan)
    if len(i) == 0:
        return exits, entries
    total, count = np.zeros((n_states, n_states, d)), np.zeros((n_states, n_states))
    np.add.at(total, (a, b), obs[i])
    np.add.at(count, (a, b), 1.0)
    mean = total / np.maximum(count, 1.0)[..., None]
    dist = np.linalg.norm(obs[i] - mean[a, b], axis=1)
    edge = a * n_states + b
    order = np.lexsort((dist, edge))  # by edge, then nearest first
    first = order[np.r_[True, edge[order][1:] != edge[order][:-1]]]
    exits[a[first], b[first]] = obs[i[first]]
    entries[a[first], b[first]] = obs[i[first] + 1]
    return exits, entries


def _means(labels: np.ndarray, points: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """Mean of `points` per label (an index tuple or array into `shape`); NaN where a label has no point."""
    total = np.zeros((*shape, points.shape[1]))
    count = np.zeros(shape)
    np.add.at(total, labels, points)
    np.add.at(count, labels, 1.0)
    c = count[..., None]
    return np.divide(total, c, out=np.full_like(total, np.nan), where=c > 0)


@dataclass(frozen=True)
class RouteTables:
    """What the routes decoder reads, built from the training data and an abstraction's labels of it. Positions
    are float32 values (held as float64) and labels int64, exactly what `to_arrays` stores, so a decoder built
    from loaded tables plans exactly like the one built at fit time."""

    walks: np.ndarray
    """(N, T, d) the training walks."""
    labels: np.ndarray
    """(N, T) the abstract state of every training observation."""
    state_means: np.ndarray
    """(S, d) mean observation of each state; NaN for a state no observation has."""
    exits: np.ndarray
    """(S, S, d) mean o of the training pairs (o, o') labelled (s, s'), s ≠ s'; NaN where there is none."""
    entries: np.ndarray
    """(S, S, d) mean o' of those pairs."""
    crossings: np.ndarray
    """(S, S, d) start of one real one-step move of the walks from s into s' (`crossing_moves`); NaN where none."""
    crossing_entries: np.ndarray
    """(S, S, d) end of that move."""

    @property
    def n_states(self) -> int:
        return len(self.state_means)

    @classmethod
    def build(cls, labels: np.ndarray, walks: np.ndarray, n_states: int, *,
              pairs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None) -> "RouteTables":
        """labels: (N, T) state of every observation of the walks (N, T, d); pairs: the training pairs as
        (o, o_next, labels of o, labels of o_next), for the edge means (all NaN without them)."""
        walks = np.asarray(walks, dtype=np.float64)
        labels = np.asarray(labels, dtype=np.int64).reshape(walks.shape[:2])
        d = walks.shape[-1]
        state_means = _means(labels.reshape(-1), walks.reshape(-1, d), (n_states,))
        exits = entries = np.full((n_states, n_states, d), np.nan)
        if pairs is not None:
            o, o_next, lab, lab_next = pairs
            moved = lab != lab_next
            edge = (lab[moved], lab_next[moved])
            exits = _means(edge, o[moved], (n_states, n_states))
            entries = _means(edge, o_next[moved], (n_states, n_states))
        cross, cross_entries = crossing_moves(labels, walks, n_states)
        return cls(_f32(walks), labels, _f32(state_means), _f32(exits), _f32(entries), _f32(cross),
                   _f32(cross_entries))

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The tables as named arrays, float32 positions and int32 labels (ready for safetensors)."""
        return {f.name: getattr(self, f.name).astype(np.int32 if f.name == "labels" else np.float32)
                for f in fields(self)}

    @classmethod
    def from_arrays(cls, arrays: dict) -> "RouteTables":
        """Inverse of `to_arrays` (numpy arrays or torch tensors)."""
        missing = [f.name for f in fields(cls) if f.name not in arrays]
        if missing:
            raise KeyError(f"route tables lack {missing}")
        return cls(**{f.name: np.asarray(arrays[f.name]).astype(np.int64 if f.name == "labels" else np.float64)
                      for f in fields(cls)})


def _f32(x: np.ndarray) -> np.ndarray:
    return np.asarray(x).astype(np.float32).astype(np.float64)


class RoutesDecoder:
    """Decodes state paths into waypoints through real observations (see the module docstring).

    Args:
        tables: the route tables (`RouteTables.build`, or loaded with `RouteTables.from_arrays`).
        route_radius: links between observations closer than this.
        missing: missing(state) → an observation for a state that no training observation has (Causal InfoGAN
            passes its generator; None: decoding through such a state is an error).
    """

    def __init__(self, tables: RouteTables, route_radius: float = ROUTE_RADIUS, *,
                 missing: Callable[[int], np.ndarray] | None = None) -> None:
        self.tables = tables
        self.route_radius = route_radius
        self.missing = missing
        self.one_way = one_way_dims(tables.walks)
        self._graphs: dict[tuple[int | None, float], RouteGraph | None] = {}
        self._routes: dict[tuple[int | None, float, int, int], np.ndarray | None] = {}
        """Found routes (node indices or None) by (state, radius, source node, target node)."""
        self._strong: dict[tuple[int | None, float], np.ndarray] = {}
        """Strong components of each graph, by (state, radius)."""
        self._reached: dict[tuple[int | None, float, int], np.ndarray] = {}
        """The strong components reachable from a source node (sorted), by (state, radius, source node)."""

    @classmethod
    def from_walks(cls, labels: np.ndarray, walks: np.ndarray, n_states: int, route_radius: float = ROUTE_RADIUS,
                   *, pairs=None, missing=None) -> "RoutesDecoder":
        """The decoder for the states `labels` (N, T) of the training walks (N, T, d) (see `RouteTables.build`)."""
        return cls(RouteTables.build(labels, walks, n_states, pairs=pairs), route_radius, missing=missing)

    def decode(self, paths, starts: np.ndarray, goals: np.ndarray) -> list[np.ndarray | None]:
        """Plans (m, d) from each start to its goal along each state path; None stays None ("no plan")."""
        starts, goals = np.asarray(starts, dtype=np.float64), np.asarray(goals, dtype=np.float64)
        return [None if p is None else
                np.concatenate([starts[i:i + 1], self.waypoints(list(p), starts[i], goals[i]), goals[i:i + 1]])
                for i, p in enumerate(paths)]

    def waypoints(self, path: list[int], start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """The waypoints strictly between start and goal: through each state a route from where the plan enters
        it to where it leaves, and each edge's exit and entry (`edge_points` with crossings)."""
        d = len(start)
        edge_pts = self.edge_points(path, crossings=True) if len(path) > 1 else np.zeros((0, d))
        ends = np.concatenate([start[None], edge_pts, goal[None]])  # start, exit1, entry1, ..., goal
        pieces: list[np.ndarray] = []
        for j, s in enumerate(path):  # one route per state of the path
            a, b = ends[2 * j], ends[2 * j + 1]
            if j > 0:
                pieces.append(a[None])
            pieces.append(self._route_points(int(s), a, b))
            if j < len(path) - 1:
                pieces.append(b[None])
        return np.concatenate(pieces).astype(np.float64, copy=False).reshape(-1, d)

    def edge_points(self, path: list[int], crossings: bool = False) -> np.ndarray:
        """Exit and entry of every edge of the path, (2 (len(path) - 1), d): the edge's pair means, or with
        `crossings` its real one-step crossing where the walks have one; the states' means where an edge has no
        pair, then `missing(state)` where a state has no observation (called in path order)."""
        t = self.tables
        d = t.walks.shape[-1]
        path = np.asarray(path, dtype=np.intp).reshape(-1)
        s, s_next = path[:-1], path[1:]
        pts = np.stack([t.exits[s, s_next], t.entries[s, s_next]], axis=1)  # (edges, exit/entry, d)
        if crossings:
            real = ~np.isnan(t.crossings[s, s_next]).any(axis=1)
            pts[real] = np.stack([t.crossings[s, s_next], t.crossing_entries[s, s_next]], axis=1)[real]
        states = np.stack([s, s_next], axis=1)
        no_pair = np.isnan(pts).any(axis=2)
        pts[no_pair] = t.state_means[states[no_pair]]
        for e, k in zip(*np.nonzero(np.isnan(pts).any(axis=2))):  # states without observations only (rare)
            if self.missing is None:
                raise CiganError(f"state {states[e, k]} has no training observation to decode it with")
            pts[e, k] = self.missing(int(states[e, k]))
        return pts.reshape(-1, d)

    def route(self, state: int, a: np.ndarray, b: np.ndarray) -> list[np.ndarray]:
        """Real observations from near a to near b (shortest route; [] if none): first through the observations
        of `state` only; where those leave a and b unconnected (a state can have several pieces), through all
        the observations, at `route_radius` and then at twice it. (Doubling inside the state was measured worse:
        on a tunnels seed the wider links joined two pieces of a state across a wall.)"""
        return list(self._route_points(state, a, b))

    def _route_points(self, state: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """`route` as an (m, d) array."""
        for s, radius in ((state, self.route_radius), (None, self.route_radius), (None, 2 * self.route_radius)):
            g = self.graph(s, radius)
            if g is None:
                continue
            src, dst = int(g.tree.query(a)[1]), int(g.tree.query(b)[1])
            if src == dst:
                return g.points[[src]]
            # plans cross the same edges again and again, so most (state, entry, exit) searches repeat
            key = (s, radius, src, dst)
            if key not in self._routes:
                self._routes[key] = _shortest_route_nodes(g, src, dst) if self._reaches(s, radius, src, dst) else None
            path = self._routes[key]
            if path is not None:
                return g.points[path]
        return np.zeros((0, self.tables.walks.shape[-1]))

    def _reaches(self, state: int | None, radius: float, src: int, dst: int) -> bool:
        """Whether any route src → dst exists in `graph(state, radius)`.

        `shortest_route` answers None exactly when there is none, but in the start's weak component it finds
        that out only by widening its search until a round settles nothing new: on door-key, where the key is
        one-way, such searches settled the whole no-key half several times over (rescaled door-key, K-means
        k=64: 256 of them took 8.4 s of the dev pairs' 15 s). A breadth-first search from src (once per source,
        cached as the strong components it reaches) tells it at the cost of one pass."""
        from scipy.sparse.csgraph import breadth_first_order, connected_components

        g = self.graph(state, radius)
        if g.components[src] != g.components[dst]:
            return False
        if (state, radius) not in self._strong:
            self._strong[state, radius] = connected_components(g.edges, directed=True, connection="strong")[1]
        strong = self._strong[state, radius]
        if strong[src] == strong[dst]:
            return True
        if (state, radius, src) not in self._reached:
            order = breadth_first_order(g.edges, src, directed=True, return_predecessors=False)
            self._reached[state, radius, src] = np.unique(strong[order])
        reached = self._reached[state, radius, src]
        i = np.searchsorted(reached, strong[dst])
        return bool(i < len(reached) and reached[i] == strong[dst])

    def graph(self, state: int | None, radius: float) -> RouteGraph | None:
        """`route_graph` over the observations of `state` (None: all of them), built once per (state, radius)."""
        key = (state, radius)
        if key not in self._graphs:
            member = None if state is None else self.tables.labels == state
            self._graphs[key] = route_graph(self.tables.walks, radius, member=member, one_way=self.one_way)
        return self._graphs[key]
