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

import hashlib
from collections import OrderedDict
from dataclasses import dataclass, fields
from typing import Callable

import numpy as np

from cigan.errors import CiganError
from cigan.planning.route_search import (LINK_PENALTY, ROUTE_SEARCH_BALL, RouteGraph, RouteSearch, one_way_dims,
                                        route_graph, shortest_route)

ROUTE_RADIUS = 0.005
"""Links join observations closer than this; it must stay well below the thinnest wall (0.02). Tunnels dev:
0.005 planned 99.25%, 0.01 92.0% (links cut wall corners), 0.003 96.75% (routes broke up)."""

# the graphs and their searches live in cigan.planning.route_search; their names stay importable from here
__all__ = ["LINK_PENALTY", "ROUTE_RADIUS", "ROUTE_SEARCH_BALL", "RouteGraph", "RouteTables", "RoutesDecoder",
           "crossing_moves", "shortest_route", "one_way_dims", "route_graph"]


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

    `decode` plans a batch at once (`routes`); `waypoints` one path, route by route (`route`). Both give the same
    waypoints (tests/test_routes.py) and share the graphs and the routes found, kept per (state, radius).
    """

    LEVELS = ((True, 1.0), (False, 1.0), (False, 2.0))
    """Where `route` searches, in turn: (inside the state only?, radius as a multiple of `route_radius`)."""

    def __init__(self, tables: RouteTables, route_radius: float = ROUTE_RADIUS, *,
                 missing: Callable[[int], np.ndarray] | None = None) -> None:
        self.tables = tables
        self.route_radius = route_radius
        self.missing = missing
        self.one_way = one_way_dims(tables.walks)
        self._graphs: dict[tuple[int | None, float], RouteGraph | None] = {}
        self._searches: dict[tuple[int | None, float], RouteSearch] = {}
        self.graphs_built = False
        """Whether `build_graphs` ran."""
        order = np.argsort(tables.labels.reshape(-1), kind="stable")  # each state's observations, in order
        bounds = np.searchsorted(tables.labels.reshape(-1)[order], np.arange(tables.n_states + 1))
        self._members = [order[lo:hi] for lo, hi in zip(bounds[:-1], bounds[1:])]

    @classmethod
    def from_walks(cls, labels: np.ndarray, walks: np.ndarray, n_states: int, route_radius: float = ROUTE_RADIUS,
                   *, pairs=None, missing=None) -> "RoutesDecoder":
        """The decoder for the states `labels` (N, T) of the training walks (N, T, d) (see `RouteTables.build`)."""
        return cls(RouteTables.build(labels, walks, n_states, pairs=pairs), route_radius, missing=missing)

    def decode(self, paths, starts: np.ndarray, goals: np.ndarray) -> list[np.ndarray | None]:
        """Plans (m, d) from each start to its goal along each state path; None stays None ("no plan"): for each
        path, as `waypoints` between its start and goal, with the routes of all the paths found together."""
        starts, goals = np.asarray(starts, dtype=np.float64), np.asarray(goals, dtype=np.float64)
        todo = [i for i, p in enumerate(paths) if p is not None]
        states = [np.asarray(list(paths[i]), dtype=np.intp) for i in todo]
        edge_pts = [self.edge_points(p, crossings=True) for p in states]  # in path order: `missing` may draw
        ends = [np.concatenate([starts[i:i + 1], e, goals[i:i + 1]]) for i, e in zip(todo, edge_pts)]
        found = self.routes(np.concatenate(states or [np.zeros(0, np.intp)]),
                            np.concatenate([e[0::2] for e in ends] or [np.zeros((0, starts.shape[1]))]),
                            np.concatenate([e[1::2] for e in ends] or [np.zeros((0, starts.shape[1]))]))
        out: list[np.ndarray | None] = [None] * len(paths)
        at = 0
        for i, p, e in zip(todo, states, edge_pts):
            pieces = [starts[i:i + 1]]
            for j in range(len(p)):  # the route through each state, then the edge's exit and entry
                pieces += [found[at + j], e[2 * j:2 * j + 2]]
            out[i] = np.concatenate(pieces + [goals[i:i + 1]]).astype(np.float64, copy=False)
            at += len(p)
        return out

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
        the observations, at `route_radius` and then at twice it (`LEVELS`). (Doubling inside the state was
        measured worse: on a tunnels seed the wider links joined two pieces of a state across a wall.)"""
        return list(self._route_points(state, a, b))

    def _route_points(self, state: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """`route` as an (m, d) array."""
        for inside, scale in self.LEVELS:
            s, radius = (state if inside else None), scale * self.route_radius
            g = self.graph(s, radius)
            if g is None:
                continue
            src, dst = int(g.tree.query(a)[1]), int(g.tree.query(b)[1])
            if src == dst:
                return g.points[[src]]
            path = self.search(s, radius).route(src, dst)
            if path is not None:
                return g.points[path]
        return np.zeros((0, self.tables.walks.shape[-1]))

    def routes(self, states: np.ndarray, a: np.ndarray, b: np.ndarray) -> list[np.ndarray]:
        """`route(states[i], a[i], b[i])` for every i as (m, d) arrays: each level's nearest nodes looked up in
        one query per graph, and its searches batched (`RouteSearch.routes`)."""
        states = np.asarray(states, dtype=np.intp)
        out = [np.zeros((0, self.tables.walks.shape[-1]))] * len(states)
        pending = np.arange(len(states))
        for inside, scale in self.LEVELS:
            radius = scale * self.route_radius
            groups = ([(int(s), pending[states[pending] == s]) for s in np.unique(states[pending])] if inside
                      else [(None, pending)])
            unrouted = []
            for s, idx in groups:  # one graph at a time
                g = self.graph(s, radius) if len(idx) else None
                if g is None:
                    unrouted.append(idx)
                    continue
                src, dst = g.tree.query(a[idx])[1], g.tree.query(b[idx])[1]
                moved = src != dst
                found = self.search(s, radius).routes(src[moved], dst[moved])
                for i, node in zip(idx[~moved], src[~moved]):
                    out[i] = g.points[[node]]
                for i, path in zip(idx[moved], found):
                    if path is not None:
                        out[i] = g.points[path]
                unrouted.append(idx[moved][np.array([p is None for p in found], dtype=bool)])
            pending = np.concatenate(unrouted) if unrouted else pending[:0]
        return out

    def build_graphs(self) -> "RoutesDecoder":
        """Build now every graph `route` can search (each state's and all the observations' at each radius of
        `LEVELS`), with their strong components, which a route otherwise builds the first time it needs them: on
        the explorer's four-rooms, the first data-protocol clicks built the all-observation graphs (up to 0.8 s
        a click) and the states' ones (docs/decisions.md "The click path"). Returns self."""
        for inside, scale in self.LEVELS:
            radius = scale * self.route_radius
            for s in (range(self.tables.n_states) if inside else [None]):
                if self.graph(s, radius) is not None:
                    self.search(s, radius).strong_components()
        self.graphs_built = True
        return self

    def search(self, state: int | None, radius: float) -> RouteSearch:
        """The searches in `graph(state, radius)` (which must exist), kept with the routes they found."""
        key = (state, radius)
        if key not in self._searches:
            self._searches[key] = (_shared(self.tables.walks, radius, self.one_way)[1] if state is None
                                   else RouteSearch(self.graph(state, radius)))
        return self._searches[key]

    def graph(self, state: int | None, radius: float) -> RouteGraph | None:
        """`route_graph` over the observations of `state` (None: all of them), built once per (state, radius);
        the one over all of them is shared by every decoder of the same walks (`_shared`)."""
        key = (state, radius)
        if key not in self._graphs:
            self._graphs[key] = (_shared(self.tables.walks, radius, self.one_way)[0] if state is None else
                                 route_graph(self.tables.walks, radius, select=self._members[state],
                                             one_way=self.one_way))
        return self._graphs[key]


_SHARED: OrderedDict[bytes, tuple[RouteGraph, RouteSearch]] = OrderedDict()
SHARED_GRAPHS = 4
"""How many graphs over all the observations `_shared` keeps (a tunnels one at twice ROUTE_RADIUS: ~10⁶ edges)."""


def _shared(walks: np.ndarray, radius: float, one_way: np.ndarray) -> tuple[RouteGraph, RouteSearch]:
    """The graph over all of `walks`' observations and its searches, kept for the next decoder of the same walks.

    A sweep fits one seed's data with every candidate (k clusters, each baseline): their decoders read the same
    walks, and each built this graph at both radii again (tunnels: ~0.9 s each) and searched the same routes
    through it from the dev pairs' starts. The graph and its routes are functions of the walks' values alone, so
    the key is a digest of them."""
    key = hashlib.blake2b(np.ascontiguousarray(walks).tobytes() + np.float64(radius).tobytes()
                          + np.asarray(one_way, dtype=bool).tobytes() + str(walks.shape).encode(),
                          digest_size=16).digest()
    if key in _SHARED:
        _SHARED.move_to_end(key)
    else:
        g = route_graph(walks, radius, one_way=one_way)
        _SHARED[key] = (g, RouteSearch(g))
        while len(_SHARED) > SHARED_GRAPHS:
            _SHARED.popitem(last=False)
    return _SHARED[key]
