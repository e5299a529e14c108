"""The rope replay graph: a visual planner that learns no model of the images, the reference a generated plan must
be read against (the rope counterpart of `cigan.baselines.replay_graph`; Savinov et al. 2018's semi-parametric
topological memory, with the paper's causal classifier as the edge test).

Nodes are the training frames. Candidate edges are each frame's `neighbours` nearest frames in pixel space plus the
runs' consecutive frames; the causal classifier scores every candidate in both directions, and a directed edge
i → j is kept when its score is at least `min_score`, costing -log(score) (so a path's cost is minus the log of the
product of its one-poke probabilities). Why the classifier and not the exact check's recovered states: the check is
the judge, and a reference built from the judge's own state estimates would be tuned to pass it; the classifier
sees only pixels, as a planner without the simulator would.

A plan snaps the start and goal images to their nearest training frames (pixel space) and returns the frames of
the cheapest path between them: with `n_frames`, the cheapest path of at most n_frames - 1 hops (Bellman-Ford
bounded by hops, since a 10-frame plan cannot show a longer path without skipping frames), its frames repeated
evenly to n_frames when it is shorter; without, the plain shortest path (Dijkstra). No path: None. It reads the
training frames at plan time, so it belongs to the data protocol only.
"""

from __future__ import annotations

import numpy as np

from cigan.errors import CiganError
from cigan.rope.check import nearest_frames
from cigan.rope.render import SIZE


class RopeReplayGraph:
    """Shortest paths through the training frames, edges by the causal classifier (see the module docstring).

    Args:
        classifier: a trained `cigan.rope.classifier.CausalClassifier`.
        neighbours: pixel-space nearest frames per frame that are candidate edges.
        min_score: the least classifier score of an edge.
        consecutive: also make the runs' consecutive frames candidates (they are one poke or a miss apart).
    """

    def __init__(self, classifier, *, neighbours: int = 16, min_score: float = 0.5, consecutive: bool = True) -> None:
        self.classifier = classifier
        self.neighbours = neighbours
        self.min_score = min_score
        self.consecutive = consecutive

    # ------------------------------------------------------------------ fit
    def fit(self, data) -> "RopeReplayGraph":
        """Build the graph over `data`'s frames (a RopeData; only frames, run and step are read)."""
        from scipy.sparse import csr_matrix

        if not 0.0 < self.min_score < 1.0:
            raise CiganError(f"min_score must be in (0, 1), got {self.min_score}")
        if self.neighbours < 1 and not self.consecutive:
            raise CiganError("no candidate edges: neighbours < 1 and consecutive=False")
        frames = np.asarray(data.frames, np.float32)
        n = len(frames)
        if n < 2:
            raise CiganError(f"the replay graph needs at least 2 frames, got {n}")
        cand = []
        if self.neighbours >= 1:
            nn = nearest_frames(frames, frames, self.neighbours, exclude_self=True)
            cand.append(np.stack([np.repeat(np.arange(n), nn.shape[1]), nn.ravel()], 1))
        if self.consecutive:
            p = data.pairs(1)
            cand += [p, p[:, ::-1]]
        pairs = np.unique(np.concatenate(cand), axis=0)
        pairs = pairs[pairs[:, 0] != pairs[:, 1]]
        score = self.classifier.pair_scores(frames[pairs[:, 0]], frames[pairs[:, 1]])
        keep = score >= self.min_score
        i, j, s = pairs[keep, 0], pairs[keep, 1], score[keep]
        # -log(s) is 0 for s = 1, which a sparse matrix would read as "no edge": floor it at a tiny positive cost.
        cost = np.maximum(-np.log(s), 1e-9)
        self.frames_ = frames
        self.graph_ = csr_matrix((cost, (i, j)), shape=(n, n))
        self.edges_ = np.stack([i, j], 1)
        self.costs_ = cost
        self.stats_ = {"frames": n, "candidates": int(len(pairs)), "edges": int(keep.sum()),
                       "candidate_score_median": float(np.median(score)) if len(score) else float("nan")}
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "graph_"):
            raise CiganError("RopeReplayGraph is not fitted: call fit(data) first")

    # ------------------------------------------------------------------ encode / plan / decode
    def encode(self, frames: np.ndarray) -> np.ndarray:
        """Index (n,) of the nearest training frame (pixel space) of each frame (n, 64, 64)."""
        self._check_fitted()
        frames = np.asarray(frames, np.float32)
        if frames.ndim != 3 or frames.shape[1:] != (SIZE, SIZE):
            raise CiganError(f"frames have shape {frames.shape}, expected (n, {SIZE}, {SIZE})")
        return nearest_frames(self.frames_, frames, 1)[:, 0]

    def plan(self, s_start, s_goal, *, max_hops: int | None = None) -> list[list[int] | None]:
        """Cheapest paths (lists of training-frame indices) from each start index to its goal index; with max_hops,
        the cheapest of at most max_hops hops. None where no path exists."""
        self._check_fitted()
        s_start, s_goal = np.asarray(s_start, np.int64), np.asarray(s_goal, np.int64)
        if s_start.shape != s_goal.shape or s_start.ndim != 1:
            raise CiganError(f"starts and goals must be matching 1-d index arrays, got {s_start.shape}, {s_goal.shape}")
        n = len(self.frames_)
        if len(s_start) and (min(s_start.min(), s_goal.min()) < 0 or max(s_start.max(), s_goal.max()) >= n):
            raise CiganError(f"start/goal indices must be in [0, {n})")
        if max_hops is not None and max_hops < 1:
            raise CiganError(f"max_hops must be at least 1, got {max_hops}")
        if max_hops is None:
            return self._dijkstra(s_start, s_goal)
        return [self._bounded(int(a), int(b), max_hops) for a, b in zip(s_start, s_goal)]

    def _dijkstra(self, s_start: np.ndarray, s_goal: np.ndarray) -> list[list[int] | None]:
        from scipy.sparse.csgraph import dijkstra

        paths: list[list[int] | None] = [None] * len(s_start)
        uniq, inv = np.unique(s_start, return_inverse=True)
        if not len(uniq):
            return paths
        _, pred = dijkstra(self.graph_, directed=True, indices=uniq, return_predecessors=True)
        for k, (row, t) in enumerate(zip(inv, s_goal)):
            s, t = int(uniq[row]), int(t)
            if s == t:
                paths[k] = [s]
                continue
            if pred[row, t] < 0:
                continue
            path = [t]
            while path[-1] != s:
                path.append(int(pred[row, path[-1]]))
            paths[k] = path[::-1]
        return paths

    def _bounded(self, s: int, t: int, max_hops: int) -> list[int] | None:
        """Bellman-Ford from s for max_hops rounds over the edge list (a path may stop early: each round keeps the
        previous distance), then the path to t read back through each round's predecessors."""
        if s == t:
            return [s]
        n = len(self.frames_)
        i, j = self.edges_[:, 0], self.edges_[:, 1]
        dist = np.full(n, np.inf)
        dist[s] = 0.0
        preds = []
        for _ in range(max_hops):
            cand = dist[i] + self.costs_
            new = dist.copy()
            np.minimum.at(new, j, cand)
            pred = np.full(n, -1, np.int64)  # -1: reached in an earlier round (no hop in this one)
            improved = new < dist
            # the edge that achieved each improved minimum
            hit = improved[j] & (cand == new[j])
            pred[j[hit]] = i[hit]
            preds.append(pred)
            dist = new
        if not np.isfinite(dist[t]):
            return None
        path, v = [t], t
        for pred in reversed(preds):
            if pred[v] >= 0:
                v = int(pred[v])
                path.append(v)
        if v != s:  # cannot happen if the rounds are consistent; guard against silent nonsense
            raise CiganError("bounded search: path reconstruction did not reach the start")
        return path[::-1]

    def decode(self, paths, n_frames: int | None = None) -> list[np.ndarray | None]:
        """Frames of each path (len, 64, 64); with n_frames, evenly subsampled or repeated to n_frames."""
        self._check_fitted()
        out: list[np.ndarray | None] = []
        for p in paths:
            if p is None:
                out.append(None)
                continue
            idx = np.asarray(p, np.int64)
            if n_frames is not None:
                idx = idx[np.round(np.linspace(0, len(idx) - 1, n_frames)).astype(int)]
            out.append(self.frames_[idx])
        return out

    def plan_frames(self, start_frames: np.ndarray, goal_frames: np.ndarray, n_frames: int | None = None
                    ) -> tuple[list[np.ndarray | None], list[list[int] | None]]:
        """encode → plan (bounded to n_frames - 1 hops when n_frames is given) → decode, for start and goal images
        (n, 64, 64). Returns (plans, paths)."""
        paths = self.plan(self.encode(start_frames), self.encode(goal_frames),
                          max_hops=None if n_frames is None else max(n_frames - 1, 1))
        return self.decode(paths, n_frames), paths
