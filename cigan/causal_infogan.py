"""Causal InfoGAN as an `Abstraction` (paper §3–§4): train, encode with Q, plan over abstract states, decode.

Planning graph (discrete latents):
  * graph="model" (paper-faithful, §4.3): T's transition matrix, edges where T(s'|s) > ε.
  * graph="data" (default since Q is also trained on real pairs, TrainConfig.real_mi_weight; that removed the
    straddling described next, and on tunnels dev seeds 0/1/2 (15k iterations) the data graph then planned
    99.5/100/100% with decoder="routes" vs 70.5/75.8/70.5% for the model graph, whose T still misses the tunnel
    edges — 97–121 reachable pairs answered "no plan"):
    P(s'|s) from counts of hard Q labels on the real training pairs (pairs that stay in one state
    not counted), edges where P > ε. The throwaway tunnels experiment found this best (97% vs 52–65%), but on
    this project's tunnels (thin dividers, 0.06-wide tunnels) it measured worse at ε = 0.05: a Q state that
    straddles a wall by even 1–2% of its points puts a cross-wall edge into the counts, and T smooths such
    rare pairs away. Dev feasibility over seeds 0–2 (15k iterations, fixed τ 0.5): model/ε 0.05 65.1%, data/ε 0.2 60.6%,
    data/ε 0.05 22.6% (see the report that introduced this module).
Decoders:
  * decoder="edges": for each planned edge s→s', the means of the real o and o' of the training pairs
    whose Q labels are (s, s') — the "exit" and "entry" points of the edge. Waypoints: start, exit₁, entry₁, …,
    goal. (97.25% in the experiment; one mean per state cuts corners, 82.8%.)
  * decoder="routes" (default; ours): the "edges" waypoints — but each edge's exit and entry are one real one-step
    move of the walks from s into s' (`_crossings`; a mean can lie inside a thin wall) — and between the entry and
    the exit of each state a route
    through the real observations of that state: Dijkstra over the one-step moves of the training walks (wall-free
    by construction of the data) plus links between observations of the state closer than `route_radius`. Added
    because the states are not convex: on tunnels a state wraps around the end of a thin wall (entered above it,
    left in the tunnel below it), so the straight hop from its entry to its exit crossed the wall (all 103 failing
    reachable dev pairs of seed 0 with real_mi_weight 1 and the data graph failed that way; "edges" 74.3%,
    "routes" 99.5%). Routes have many waypoints (30–140 on tunnels) and take 2–5 s for 400 plans.
  * decoder="generator": with one z per plan, each edge decoded as the generated pair G(z, s, s') (G1 then G2);
    the best of `n_samples` z by the mean discriminator logit (the paper's best-of-K by D).
  * decoder="sequential": the paper's chain o₁ = G1(z, s₁, s₂), o_{t+1} = G2(z, o_t, s_t, s_{t+1}), best of K by D.
Continuous latents: the plan is a linear interpolation between the Q means of start and goal (`n_interp` steps),
decoded by the generator ("edges" means "generator" there). Plans always begin at the real start and end at the
real goal.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from cigan.abstraction import Abstraction
from cigan.data import Dataset
from cigan.domains import PlanarDomain
from cigan.errors import CiganError
from cigan.model import checkpoint
from cigan.model.config import TrainConfig
from cigan.model.train import CausalInfoGANModel, train
from cigan.planning import TransitionGraph

GRAPHS = ("data", "model")
LINK_PENALTY = 3.0
"""Routes: a short link between two observations costs this many times its length (walk moves cost their length).
Shortest routes hug wall corners, and a short link there can clip the corner: on tunnels seed 0 (dev) every
failure was a 0.004 link across the end of a wall; penalty 1: 95.25%, 3: 100%, 10: 100% with longer plans."""
RESTART_SEED_STEP = 1000
"""Restart k trains with seed + k · RESTART_SEED_STEP (far from the next seeds of a 5-seed benchmark)."""
DECODERS = ("edges", "routes", "generator", "sequential")

__all__ = ["CausalInfoGAN", "straddling_share", "GRAPHS", "DECODERS"]


def straddling_share(labels: np.ndarray, regions: np.ndarray) -> float:
    """Share of points whose abstract state lies mostly in another region (e.g. room) than the point itself.

    labels: (n,) state ids; regions: (n,) region ids (for tunnels: y > -0.1). 0 means no state straddles."""
    labels, regions = np.asarray(labels), np.asarray(regions).astype(np.int64)
    if len(labels) == 0:
        return 0.0
    wrong = 0
    for s in np.unique(labels):
        r = regions[labels == s]
        wrong += len(r) - np.bincount(r).max()
    return float(wrong / len(labels))


class CausalInfoGAN(Abstraction):
    """Causal InfoGAN: Q's hard labels are the abstract states; Dijkstra plans over them; see the module doc.

    Args:
        domain: the planar domain.
        seed: training seed (TrainConfig.seed).
        graph: "data" (default) or "model" (see the module docstring).
        decoder: "routes" (default), "edges", "generator" or "sequential".
        route_radius: decoder "routes" — links between observations closer than this (see _route_in_state). 0.005 on tunnels dev seed 0: 99.25%; 0.01: 92.0% (links cut wall
            corners); 0.003: 96.75% (routes broke up). It must stay well below the thinnest wall.
        epsilon: edge threshold ε on P(s'|s) (data graph) or T(s'|s) (model graph); e⁻³ ≈ 0.05 as the authors.
        count_self: data graph — count pairs that stay in one state (see TransitionGraph.from_labels).
        n_samples: generator decoders — best of this many noise samples z, scored by D.
        n_interp: continuous latent — interpolation steps between start and goal codes.
        restarts: train up to this many models (seeds seed, seed + 1000, ...) and keep the one with the best
            feasibility on the domain's dev pairs (never the test pairs), stopping at the first that reaches
            `restart_target`. The time of every restart is part of `fit`. Why: a seed fails when one of its states
            mixes two sides of a wall or two key layers — one false edge then answers half of door-key's
            unreachable pairs with a plan — and that happens on some seeds whatever the recipe (see README).
        restart_target: dev feasibility at which no further restart is trained.
        progress: show a tqdm bar while training.
        log_dir: TensorBoard log folder for training (None: no logs).
        **config: any TrainConfig field (latent, iterations, lr_g, ...).
    """

    def __init__(self, domain: PlanarDomain, *, seed: int = 0, graph: str = "data", decoder: str = "routes",
                 epsilon: float = 0.05, count_self: bool = False, n_samples: int = 32, n_interp: int = 10,
                 route_radius: float = 0.005, restarts: int = 1, restart_target: float = 0.99,
                 progress: bool = True, log_dir: str | Path | None = None, **config) -> None:
        self.domain = domain
        self.seed = seed
        self.graph = graph
        self.decoder = decoder
        self.epsilon = epsilon
        self.count_self = count_self
        self.n_samples = n_samples
        self.n_interp = n_interp
        self.route_radius = route_radius
        self.restarts = restarts
        self.restart_target = restart_target
        self.restart_dev_: list[float] = []
        """Dev feasibility of each restart, in training order (empty with restarts=1)."""
        self.progress = progress
        self.log_dir = log_dir
        self.config = config
        if graph not in GRAPHS:
            raise CiganError(f"graph must be one of {', '.join(GRAPHS)}, got {graph!r}")
        if decoder not in DECODERS:
            raise CiganError(f"decoder must be one of {', '.join(DECODERS)}, got {decoder!r}")
        if restarts < 1:
            raise CiganError(f"restarts must be ≥ 1, got {restarts}")
        if "seed" in config:
            raise CiganError("give the seed as CausalInfoGAN(seed=...), not inside the training config")
        self.train_config = TrainConfig(seed=seed, **config).validate()
        if graph == "model" and self.train_config.variant != "causal":
            raise CiganError(f"graph='model' needs a transition model; variant {self.train_config.variant!r} "
                             "has none (use graph='data')")

    # ------------------------------------------------------------------ fitting
    def fit(self, data: Dataset, *, callback=None) -> "CausalInfoGAN":
        """Train on `data`; `callback(model, iteration, losses)` is passed to `train` (called every
        `log_every` iterations, the model in eval mode; returning False stops training early). With
        `restarts` > 1, the best of the restarts on the dev pairs (see the class doc)."""
        best: tuple[float, CausalInfoGANModel, dict] | None = None
        self.restart_dev_ = []
        for k in range(self.restarts):
            config = replace(self.train_config, seed=self.seed + RESTART_SEED_STEP * k)
            log_dir = self.log_dir if self.log_dir is None or self.restarts == 1 else Path(self.log_dir) / f"restart{k}"
            model = train(self.domain, data, config, log_dir=log_dir, progress=self.progress, callback=callback)
            self._attach(model, self._tables(model, data))
            if self.restarts == 1:
                return self
            feasibility = self.dev_feasibility()
            self.restart_dev_.append(feasibility)
            if best is None or feasibility > best[0]:
                best = (feasibility, model, self.tables_)
            if feasibility >= self.restart_target:
                break
        return self._attach(best[1], best[2])

    def dev_feasibility(self) -> float:
        """Feasibility of this model's plans on the domain's fixed dev pairs (cigan.evaluation.pairs)."""
        from cigan.evaluation.metrics import score
        from cigan.evaluation.pairs import evaluation_set

        dev = evaluation_set(self.domain, "dev")
        return score(self.domain, dev, self.plan_observations(dev.starts, dev.goals))[0]["feasibility"]

    @classmethod
    def from_model(cls, domain: PlanarDomain, model: CausalInfoGANModel, data: Dataset, **options) -> "CausalInfoGAN":
        """Wrap an already trained model; `data` gives the planning tables (labels of the training pairs)."""
        self = cls(domain, seed=model.config.seed, **options, **_config_kwargs(model.config))
        return self._attach(model, self._tables(model, data))

    def with_options(self, **options) -> "CausalInfoGAN":
        """The same trained model with other planning options (graph, decoder, epsilon, ...), without retraining."""
        model = self._check_fitted()
        planning = {"graph": self.graph, "decoder": self.decoder, "epsilon": self.epsilon,
                    "count_self": self.count_self, "n_samples": self.n_samples, "n_interp": self.n_interp,
                    "route_radius": self.route_radius, "restarts": self.restarts,
                    "restart_target": self.restart_target, "progress": self.progress, "log_dir": self.log_dir}
        planning.update(options)
        new = type(self)(self.domain, seed=self.seed, **planning, **self.config)
        return new._attach(model, self.tables_)

    @staticmethod
    def _tables(model: CausalInfoGANModel, data: Dataset) -> dict[str, np.ndarray]:
        """Planning tables from the real data: transition counts, edge exit/entry means, state means."""
        if not model.latent.discrete:
            return {}
        n_states, obs_dim = model.latent.num_states, model.obs_dim
        lab, lab_next = model.encode_index(data.o), model.encode_index(data.o_next)
        moved = lab != lab_next
        counts_all = np.zeros((n_states, n_states))
        np.add.at(counts_all, (lab, lab_next), 1.0)
        exit_sum = np.zeros((n_states, n_states, obs_dim))
        entry_sum = np.zeros((n_states, n_states, obs_dim))
        np.add.at(exit_sum, (lab[moved], lab_next[moved]), data.o[moved])
        np.add.at(entry_sum, (lab[moved], lab_next[moved]), data.o_next[moved])
        c = counts_all[..., None]
        exits = np.divide(exit_sum, c, out=np.full_like(exit_sum, np.nan), where=c > 0)
        entries = np.divide(entry_sum, c, out=np.full_like(entry_sum, np.nan), where=c > 0)
        obs = data.observations
        lab_obs = model.encode_index(obs)
        state_counts = np.bincount(lab_obs, minlength=n_states).astype(np.float64)
        state_sum = np.zeros((n_states, obs_dim))
        np.add.at(state_sum, lab_obs, obs)
        sc = state_counts[:, None]
        state_means = np.divide(state_sum, sc, out=np.full_like(state_sum, np.nan), where=sc > 0)
        crossings, crossing_entries = _crossings(lab_obs, obs, data.trajectories.shape[1], n_states)
        tables = {"pair_counts": counts_all, "exits": exits, "entries": entries, "state_means": state_means,
                  "state_counts": state_counts, "route_points": obs, "route_labels": lab_obs.astype(np.float64),
                  "route_length": np.array([float(data.trajectories.shape[1])]),
                  "crossings": crossings, "crossing_entries": crossing_entries}
        # rounded to float32 as `save` stores them, so a loaded model plans exactly like the fitted one
        return {k: v.astype(np.float32).astype(np.float64) for k, v in tables.items()}

    def _attach(self, model: CausalInfoGANModel, tables: dict[str, np.ndarray]) -> "CausalInfoGAN":
        self.model_ = model
        self.tables_ = tables
        self.graph_ = None
        self.__dict__.pop("_route_cache", None)
        if model.latent.discrete:
            if self.graph == "data":
                counts = tables["pair_counts"].copy()
                if not self.count_self:
                    np.fill_diagonal(counts, 0.0)
                rows = counts.sum(axis=1, keepdims=True)
                p = np.divide(counts, rows, out=np.zeros_like(counts), where=rows > 0)
                self.graph_ = TransitionGraph(p, self.epsilon)
            else:
                if model.config.variant != "causal":
                    raise CiganError(f"graph='model' needs a transition model; variant {model.config.variant!r} "
                                     "has none (use graph='data')")
                with torch.no_grad():
                    t = model.latent.transition_matrix().double().numpy()
                self.graph_ = TransitionGraph(t, self.epsilon)
        return self

    def _check_fitted(self) -> CausalInfoGANModel:
        if not hasattr(self, "model_"):
            raise CiganError("this CausalInfoGAN is not trained yet: call fit(data) or CausalInfoGAN.load(...)")
        return self.model_

    # ------------------------------------------------------------------ save / load
    def save(self, directory: str | Path) -> Path:
        """Checkpoint the model and its planning tables (see cigan.model.checkpoint)."""
        model = self._check_fitted()
        # float32 tables (and int32 labels) halve the file: positions need no more than ~1e-7 precision
        extras = {k: torch.as_tensor(v).to(torch.int32 if k == "route_labels" else torch.float32)
                  for k, v in self.tables_.items()}
        return checkpoint.save(model, directory, extras=extras, meta={"planning": {
            "graph": self.graph, "decoder": self.decoder, "epsilon": self.epsilon, "count_self": self.count_self,
            "n_samples": self.n_samples, "n_interp": self.n_interp, "route_radius": self.route_radius},
            "restart_dev_feasibility": self.restart_dev_})

    @classmethod
    def load(cls, directory: str | Path, domain: PlanarDomain, *, latent: str | None = None, **options
             ) -> "CausalInfoGAN":
        """Load a checkpoint saved by `save`; planning options default to the saved ones, `options` override."""
        model = checkpoint.load(directory, domain, latent=latent)
        planning = dict(model.meta.get("planning", {}))
        planning.update(options)
        self = cls(domain, seed=model.config.seed, progress=False, **planning, **_config_kwargs(model.config))
        tables = {k: v.double().numpy() for k, v in model.extras.items()}
        if model.latent.discrete and "pair_counts" not in tables:
            raise CiganError(f"checkpoint {str(directory)!r} has no planning tables (saved without CausalInfoGAN?)")
        return self._attach(model, tables)

    # ------------------------------------------------------------------ encode / plan / decode
    def encode(self, obs: np.ndarray) -> np.ndarray:
        """Hard Q labels: state indices (n,) for discrete latents, Q means (n, dim) for the continuous one."""
        model = self._check_fitted()
        obs = np.asarray(obs, dtype=np.float64).reshape(-1, model.obs_dim)
        if model.latent.discrete:
            return model.encode_index(obs)
        return model.encode_codes(obs).double().numpy()

    def plan(self, s_start: np.ndarray, s_goal: np.ndarray) -> list[Sequence | None]:
        model = self._check_fitted()
        if model.latent.discrete:
            return self.graph_.shortest_paths(s_start, s_goal)
        s_start, s_goal = np.atleast_2d(s_start), np.atleast_2d(s_goal)
        w = np.linspace(0.0, 1.0, self.n_interp + 1)[:, None]
        return [(1 - w) * a[None] + w * b[None] for a, b in zip(s_start, s_goal)]

    def decode(self, paths, starts, goals) -> list[np.ndarray | None]:
        model = self._check_fitted()
        starts, goals = np.asarray(starts, dtype=np.float64), np.asarray(goals, dtype=np.float64)
        gen = torch.Generator().manual_seed(self.seed + 2)  # decoding is deterministic for a given model
        out: list[np.ndarray | None] = []
        for i, p in enumerate(paths):
            if p is None:
                out.append(None)
                continue
            if model.latent.discrete and self.decoder == "routes":
                mid = self._routed_waypoints(list(p), starts[i], goals[i])
            elif model.latent.discrete and len(p) == 1:
                mid = np.zeros((0, model.obs_dim))
            elif model.latent.discrete and self.decoder == "edges":
                mid = self._edge_waypoints(list(p))
            else:
                codes = (model.latent.state_codes()[list(p)] if model.latent.discrete
                         else torch.as_tensor(np.asarray(p), dtype=torch.float32))
                mid = self._generate(codes, gen)
            out.append(np.concatenate([starts[i:i + 1], mid, goals[i:i + 1]]))
        return out

    def _edge_waypoints(self, path: list[int], crossings: bool = False) -> np.ndarray:
        """Exit and entry points of every edge; state means (then the generator) where an edge has no data.
        `crossings`: a real one-step move of the walks from s to s' where there is one (see `_crossings`)."""
        t = self.tables_
        use = crossings and "crossings" in t
        pts = []
        for s, s_next in zip(path[:-1], path[1:]):
            exits, entries = t["exits"], t["entries"]
            if use and not np.isnan(t["crossings"][s, s_next]).any():
                exits, entries = t["crossings"], t["crossing_entries"]
            for table, state in ((exits, s), (entries, s_next)):
                q = table[s, s_next]
                if np.isnan(q).any():
                    q = t["state_means"][state]
                if np.isnan(q).any():
                    q = self._generate(self.model_.latent.state_codes()[[state, state]],
                                       torch.Generator().manual_seed(self.seed + 3))[0]
                pts.append(q)
        return np.asarray(pts, dtype=np.float64)

    def _routed_waypoints(self, path: list[int], start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """"edges" waypoints with a route through the state's real observations between entry and exit."""
        edge_pts = self._edge_waypoints(path, crossings=True) if len(path) > 1 else np.zeros((0, len(start)))
        ends = np.concatenate([start[None], edge_pts, goal[None]])  # start, exit1, entry1, ..., goal
        pts: list[np.ndarray] = []
        for j, s in enumerate(path):
            a, b = ends[2 * j], ends[2 * j + 1]
            if j > 0:
                pts.append(a)
            pts.extend(self._route_in_state(s, a, b))
            if j < len(path) - 1:
                pts.append(b)
        return np.asarray(pts, dtype=np.float64).reshape(-1, len(start))

    def _route_in_state(self, s: int, a: np.ndarray, b: np.ndarray) -> list[np.ndarray]:
        """Real observations from near a to near b (shortest route; [] if none): first through the observations
        of state s only; where those links leave a and b unconnected (a state can have several pieces), through
        all the observations, at `route_radius` and then at twice it. (Doubling inside the state, up to 8×, was
        measured worse: on tunnels seed 2 the 0.04 links joined two pieces of a state across a 0.02 wall.)"""
        from scipy.sparse.csgraph import dijkstra
        for state, radius in ((s, self.route_radius), (None, self.route_radius), (None, 2 * self.route_radius)):
            g = self._state_graph(state, radius)
            if g is None:
                continue
            pts, tree, graph = g
            src, dst = int(tree.query(a)[1]), int(tree.query(b)[1])
            if src == dst:
                return [pts[src]]
            dist, pred = dijkstra(graph, directed=True, indices=src, return_predecessors=True)
            if np.isfinite(dist[dst]):
                route = [dst]
                while route[-1] != src:
                    route.append(int(pred[route[-1]]))
                return [pts[k] for k in reversed(route)]
        return []

    def _state_graph(self, s: int | None, radius: float):
        """(points, KD-tree, sparse graph) over the real observations of state s (None: all of them): the walks'
        one-step moves inside the set plus links shorter than `radius` (see the comments for direction)."""
        from scipy.sparse import coo_matrix
        from scipy.spatial import cKDTree
        cache = self.__dict__.setdefault("_route_cache", {})
        if (s, radius) in cache:
            return cache[(s, radius)]
        t = self.tables_
        if "route_points" not in t:
            raise CiganError("decoder='routes' needs the route tables (retrain or wrap with from_model)")
        pts_all, lab = t["route_points"], t["route_labels"].astype(np.int64)
        length = int(t["route_length"].ravel()[0])
        member = np.ones(len(lab), dtype=bool) if s is None else lab == s
        idx = np.flatnonzero(member)
        if len(idx) == 0:
            cache[(s, radius)] = None
            return None
        pts = pts_all[idx]
        local = np.full(len(lab), -1)
        local[idx] = np.arange(len(idx))
        step = idx[(idx % length != length - 1)]  # one-step moves of the walks inside the set
        step = step[member[np.minimum(step + 1, len(lab) - 1)]]
        i1, j1 = local[step], local[step + 1]
        tree = cKDTree(pts)
        near = tree.query_pairs(radius, output_type="ndarray")
        # A walk's move is taken backwards too, unless it changes a dimension that only ever changes one way in
        # the data (door-key's key: never dropped, so the reverse of a pick-up is no move); a short link that
        # changes such a dimension is dropped. Mazes and tunnels have none: every move goes both ways.
        one_way = self._one_way_dims()
        moved_one_way = np.abs(pts[j1] - pts[i1])[:, one_way].max(1, initial=0.0) > 0
        near = near[~(np.abs(pts[near[:, 1]] - pts[near[:, 0]])[:, one_way].max(1, initial=0.0) > 0)]
        back = ~moved_one_way
        i = np.concatenate([i1, j1[back], near[:, 0], near[:, 1]])
        j = np.concatenate([j1, i1[back], near[:, 1], near[:, 0]])
        w = np.linalg.norm(pts[i] - pts[j], axis=1) + 1e-9
        w[len(i1) + int(back.sum()):] *= LINK_PENALTY
        graph = coo_matrix((w, (i, j)), shape=(len(idx), len(idx))).tocsr()
        cache[(s, radius)] = (pts, tree, graph)
        return cache[(s, radius)]

    def _one_way_dims(self) -> np.ndarray:
        """Dimensions (bool mask) that change in only one direction over all the walks' moves, e.g. a key flag."""
        t = self.tables_
        pts, length = t["route_points"], int(t["route_length"].ravel()[0])
        walks = pts.reshape(-1, length, pts.shape[1])
        delta = np.diff(walks, axis=1).reshape(-1, pts.shape[1])
        return ((delta > 0).any(0) != (delta < 0).any(0))

    @torch.no_grad()
    def _generate(self, codes: torch.Tensor, gen: torch.Generator) -> np.ndarray:
        """Waypoints for a code sequence (m, dim), m ≥ 2: best of n_samples z by the mean D logit."""
        model = self.model_
        G, D = model.generator, model.discriminator
        k, m = self.n_samples, codes.shape[0]
        z = model.noise(k, gen)  # one z per candidate plan, fixed along it
        c = codes.to(z.dtype)
        if self.decoder == "sequential":
            obs = [G.first(z, c[0].expand(k, -1), c[1].expand(k, -1))]
            for j in range(m - 1):
                obs.append(G.step(z, obs[-1], c[j].expand(k, -1), c[j + 1].expand(k, -1)))
            seq = torch.stack(obs, 1)  # (k, m, obs_dim)
            score = torch.stack([D(seq[:, j], seq[:, j + 1]) for j in range(m - 1)], 1).mean(1)
        else:  # each edge as a generated pair G(z, s, s') = (exit, entry)
            pairs = [G(z, c[j].expand(k, -1), c[j + 1].expand(k, -1)) for j in range(m - 1)]
            seq = torch.stack([x for pair in pairs for x in pair], 1)  # (k, 2(m-1), obs_dim)
            score = torch.stack([D(a, b) for a, b in pairs], 1).mean(1)
        return model.from_net(seq[int(score.argmax())]).double().numpy()

    # ------------------------------------------------------------------ diagnostics
    def straddling(self, obs: np.ndarray, regions: np.ndarray) -> float:
        """`straddling_share` of the Q labels of `obs` against their region ids (discrete latents)."""
        return straddling_share(self.encode(obs), regions)


def _crossings(labels: np.ndarray, obs: np.ndarray, length: int, n_states: int) -> tuple[np.ndarray, np.ndarray]:
    """For every edge s → s', one real one-step move of the walks that leaves s into s': the one whose start is
    nearest the mean start of all such moves. (S, S, d) exits and entries, NaN where no walk crosses.

    Why not the means themselves (decoder "edges"): the mean of points on both sides of a thin wall can lie inside
    it — on a maze seed that was every failing plan (a 0.003 hop into a 0.02 wall). A real move is wall-free."""
    d = obs.shape[1]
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


def _config_kwargs(config: TrainConfig) -> dict:
    d = config.to_dict()
    d.pop("seed")
    return d
