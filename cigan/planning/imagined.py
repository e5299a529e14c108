"""Planning in imagination: a graph over observations the generator hallucinates, edges scored by the critic.

The `imagined` protocol: at plan time only trained networks are used — no training observation, count table or
route. The nodes are samples of the generator G(z, s, s') for every abstract state s (s' from T, or from the
prior for InfoGAN); two nodes are linked when they are at most one hop apart (the critic's hop radius, learned
from the data's move lengths) and the reachability critic C (`cigan.model.critic`) accepts the straight move
between them. A plan is the shortest path from the start to the goal through the nodes (start and goal linked
in the same way), so every waypoint between the real start and goal is an observation G generated, and a goal
that no chain of accepted hops reaches is answered "no plan".

This follows the authors' follow-up, Hallucinative Topological Memory (Liu et al. 2020): nodes hallucinated by
a generative model, edges scored by a learned model, shortest path.
"""

from __future__ import annotations

import copy
import hashlib
import json
import logging
from dataclasses import asdict, dataclass, replace
from functools import cached_property

import numpy as np
import torch
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

__all__ = ["ImaginedConfig", "HallucinatedGraph", "LINK_FIELDS", "SAVED_PREFIX"]

log = logging.getLogger(__name__)

SAVED_PREFIX = "imagined."
"""Checkpoint extras of a saved hallucinated graph (`HallucinatedGraph.to_extras`) start with this."""

LINK_FIELDS = ("link_threshold", "link_trust")
"""ImaginedConfig fields used only for the hops that link a start or goal, not for the graph's nodes and edges."""


@dataclass(frozen=True)
class ImaginedConfig:
    """How the hallucinated graph is built and searched."""

    n_nodes: int = 16000
    """Generated observations (half G1's o, half G2's o'), the states cycled in turn. With 8,000 the 0.06-wide
    top tunnel got 11 nodes on the shipped tunnels model and its chain broke (dev 84%); 16,000: 38, dev 100%."""
    threshold: float = 0.4
    """A hop between two nodes is accepted when C(o, o') exceeds this (a possible move scores about 0.5, a wall
    crossing ~0). A wrong hop between nodes is a wormhole for every plan, so this is stricter than
    `link_threshold` (dev, threshold 0.3 for every hop → 0.4 here: four-rooms seed 0 70.25 → 98.5%, spiral seed 3
    65.75 → 98.75%; docs/decisions.md)."""
    link_threshold: float | None = 0.3
    """The threshold of the hops that link a real start or goal to the nodes (None: `threshold`). The critic's
    field is noisy at single points (±0.15 within 0.003 in free space, door-key seed 0), and a start in a low spot
    would have no accepted hop at all; a wrong link misleads only the plans from that start."""
    link_trust: float = 0.01
    """The first this much (data units) of a hop out of a real start, and the last of a hop into a real goal, is
    not checked: the point itself is known to be free, and the critic's field is low within about a wall's blur
    of walls and of the map's edge, where starts and goals may lie. Less than half the thinnest wall (0.02), so
    no wall fits in the part left out."""
    change_threshold: float = 0.4
    """... and a hop that changes a one-way dimension (picks up the key) when C exceeds this (with 0.3: 21 of
    door-key seed 0's 400 dev plans picked the key up just outside its region)."""
    radius: float = 1.0
    """Nodes are linked up to this many hop radii apart."""
    neighbours: int = 32
    """... and only to their this many nearest nodes (the hop radius of door-key holds thousands)."""
    sparse_degree: int = 8
    """A node (or start, goal) with fewer accepted hops than this is linked again, to its `sparse_neighbours`
    nearest nodes up to `sparse_radius` hop radii: in a narrow tunnel the nearest nodes lie across the walls (all
    rejected) and G's samples thin out under a divider, so the next node along the tunnel can be farther than
    `neighbours` and `radius` reach. Measured on tunnels seed 4 (dev): 76.0% without, the gaps under the
    dividers 0.11 and 0.13 wide against a hop radius of 0.105. 0: off."""
    sparse_neighbours: int = 128
    sparse_radius: float = 1.5
    spacing: float = 0.005
    """The critic checks points along a hop at most this far apart (a quarter of the thinnest wall)."""
    margin: float = 0.01
    """The hops of a found plan are also checked bowed this far out to either side (`ReachabilityCritic.forward`);
    a hop that fails is removed and the plan searched again (lazy checking, as in Lazy PRM: only the hops on
    candidate paths pay for it). Without it the shortest paths cut the corners of walls between two checked
    points (tunnels, uniform nodes, dev: most infeasible plans). 0: off."""
    change_margin: float = 0.02
    """A hop that changes a one-way dimension (picks up the key) must pass the critic with its segment moved this
    far either way in x and y (`ReachabilityCritic.forward`). Measured on door-key seed 0 (dev): without it the
    shortest paths turned the key on 0.003-0.015 outside the key region, where the learned region's edge is
    blurred. 0: off."""
    change_cost: float = 0.3
    """A hop that changes a one-way dimension costs this × (1 − C) on top of its length, so that of the
    pick-ups along the way the search takes the one the critic is surest of, not the first above the threshold
    (those are at the learned region's blurred edge). 0: length only."""
    repair_rounds: int = 30
    """At most this many rounds of search and removal per plan call; a pair still unresolved gets "no plan"."""
    uniform_transitions: bool = False
    """Discrete Causal InfoGAN: generate nodes for every pair (s, s') with T(s'|s) > `min_transition` in equal
    numbers instead of s' ~ T(s'|s). Measured on tunnels (dev, seed 0): the same 75% as s' ~ T, but the rare
    pairs' nodes made hops the critic wrongly accepted (infeasible plans instead of "no plan")."""
    min_transition: float = 1e-3
    """See `uniform_transitions`."""
    nodes: str = "generator"
    """"generator": G's samples (the imagined protocol); "uniform": uniform random points over the data's extent
    — a control that asks how much of the planning the critic does alone."""
    noise_scale: float = 1.0
    """The noise z of the hallucinated nodes is drawn from N(0, noise_scale²): above 1 it reaches the edges of
    each state's region, which a GAN's samples leave thin."""
    chain_steps: int = 0
    """Also add the observations of this many further steps of the sequential generator from each o,
    o_{t+1} = G2(z, o_t, s, s') (§4.4), as nodes."""
    seed: int = 0
    """Seeds the noise z and the codes of the hallucinated nodes (plans are deterministic)."""


class HallucinatedGraph:
    """The nodes and accepted hops for one trained model; `plan` answers start/goal batches."""

    def __init__(self, model, config: ImaginedConfig = ImaginedConfig(),
                 saved: dict[str, torch.Tensor] | None = None) -> None:
        """`saved`: the extras of a graph saved with this model (`to_extras`). Used when they were made under
        the same config (LINK_FIELDS aside) and their hop verdicts fit the candidate hops found again from their
        nodes, which skips the critic's verdicts on every candidate hop (a minute or two on 2 CPU cores);
        otherwise the graph is built afresh (and a mismatch logged)."""
        critic = getattr(model, "critic", None)
        if critic is None:
            from cigan.errors import CiganError
            raise CiganError("the imagined protocol needs a reachability critic: this checkpoint has none "
                             "(retrain with a critic, or use protocol 'data')")
        self.model, self.critic, self.config = model, critic, config
        self.radius = float(critic.hop) * config.radius
        verdicts = self._saved_verdicts(saved) if saved else None
        self.nodes = self._hallucinate() if verdicts is None else verdicts[0]
        self.tree = cKDTree(self.nodes[:, :2])
        hops = self._judged_hops(None if verdicts is None else verdicts[1:4])
        if hops is None:  # the saved verdicts are of other candidate hops (another scipy's neighbour search?)
            log.warning("a saved hallucinated graph's hop verdicts do not fit the hops found again from its nodes: "
                        "its hops are judged afresh")
            hops, verdicts = self._judged_hops(None), None
        pairs, ok, more, more_ok = hops
        self._verdict_bits = (ok, more_ok)
        self.edges = np.concatenate([pairs[ok], more[more_ok]])
        length = np.linalg.norm(self.nodes[self.edges[:, 0], :2] - self.nodes[self.edges[:, 1], :2], axis=1)
        self._length = length + 1e-9 + self._change_cost(self.nodes[self.edges[:, 0]], self.nodes[self.edges[:, 1]])
        self._csr: csr_matrix | None = None  # `_base_graph`
        margins = None if verdicts is None else verdicts[4]
        fits = margins is not None and len(self.edges) <= len(margins) < len(self.edges) + 8  # whole bytes
        self._saved_margins = np.where(margins[:len(self.edges)], 1, -1).astype(np.int8) if fits else None
        """The margin check of every edge as saved with the graph (`check_margins`), or None."""
        self._margin_state = (np.zeros(len(self.edges), dtype=np.int8) if self._saved_margins is None
                              else self._saved_margins.copy())
        """Each edge under the margin check: 0 not checked yet, 1 passed, -1 failed (kept across `plan` calls, so
        the graph searched is always "every hop that passes both checks", whatever was asked before)."""

    def relinked(self, config: ImaginedConfig) -> "HallucinatedGraph":
        """This graph's nodes and edges under `config`, which may differ from this graph's only in LINK_FIELDS (the
        links of starts and goals are made per `plan` call); the margin checks start afresh, as in a new graph."""
        if replace(config, **{f: getattr(self.config, f) for f in LINK_FIELDS}) != self.config:
            raise ValueError(f"relinked: only {', '.join(LINK_FIELDS)} may differ from the graph's config")
        graph = copy.copy(self)
        fresh = np.zeros_like(self._margin_state) if self._saved_margins is None else self._saved_margins.copy()
        graph.config, graph._margin_state, graph._csr = config, fresh, None
        return graph

    def check_margins(self, chunk: int = 65536) -> None:
        """Run the margin check (`ImaginedConfig.margin`) of every edge not checked yet, so that `to_extras`
        saves them all and a plan call searches once instead of checking the hops of each candidate path (on the
        shipped models, 2-5 searches and 20-40 ms of critic calls per click). The result is what lazy checking
        converges to: the shortest path among the hops that pass both checks (only a pair that exhausted
        `repair_rounds` differs: it gets its plan instead of "no plan")."""
        if self.config.margin <= 0:
            return
        todo = np.flatnonzero(self._margin_state == 0)
        for s in range(0, len(todo), chunk):
            h = todo[s:s + chunk]
            passed = self._accept_margin(self.nodes[self.edges[h, 0]], self.nodes[self.edges[h, 1]])
            self._margin_state[h[passed]] = 1
            self._fail(h[~passed])

    # ------------------------------------------------------------------ saved graphs
    def _graph_config(self) -> str:
        """The config fields the nodes and edges depend on (all but LINK_FIELDS), as JSON."""
        return json.dumps({k: v for k, v in asdict(self.config).items() if k not in LINK_FIELDS}, sort_keys=True)

    def to_extras(self) -> dict[str, torch.Tensor]:
        """This graph as checkpoint extras: the config it was built under, its nodes and the critic's verdict on
        each candidate hop (one bit each). Only trained networks made them, so a checkpoint holding them still
        holds no training data (the imagined protocol)."""
        ok, more_ok = self._verdict_bits
        margins = {}  # every edge's margin check, once all are made (`check_margins`)
        if self.config.margin > 0 and len(self.edges) and not (self._margin_state == 0).any():
            margins[f"{SAVED_PREFIX}margins"] = torch.from_numpy(np.packbits(self._margin_state > 0))
        text = np.frombuffer(self._graph_config().encode(), dtype=np.uint8)
        nodes = self.nodes.astype(np.float32)  # G's outputs are float32: half the bytes, nothing lost ...
        if not np.array_equal(nodes, self.nodes):  # ... unless they are not
            nodes = self.nodes
        return {f"{SAVED_PREFIX}config": torch.from_numpy(text.copy()),
                f"{SAVED_PREFIX}nodes": torch.from_numpy(nodes.copy()),
                f"{SAVED_PREFIX}counts": torch.tensor([len(ok), len(more_ok)], dtype=torch.int64),
                f"{SAVED_PREFIX}verdicts": torch.from_numpy(np.packbits(np.concatenate([ok, more_ok]))),
                f"{SAVED_PREFIX}hops_sha256": torch.from_numpy(np.frombuffer(self._hops_digest, np.uint8).copy()),
                **margins}

    def _saved_verdicts(self, saved: dict[str, torch.Tensor]):
        """(nodes, verdicts of the first look's hops, of the second look's, SHA-256 of those hops, each edge's
        margin check or None) from `to_extras`'s tensors, or None when they were made under another config or are
        not a whole saved graph."""
        keys = [f"{SAVED_PREFIX}{k}" for k in ("config", "nodes", "counts", "verdicts", "hops_sha256")]
        if not all(k in saved for k in keys):
            log.warning("a saved hallucinated graph lacks %s: the graph is built afresh",
                        [k for k in keys if k not in saved])
            return None
        config, nodes, counts, bits, digest = (saved[k].numpy() for k in keys)
        if config.tobytes().decode(errors="replace") != self._graph_config():
            log.info("the saved hallucinated graph was built under another config: the graph is built afresh")
            return None
        n_first, n_more = (int(c) for c in counts)
        verdicts = np.unpackbits(bits, count=n_first + n_more).astype(bool) if len(bits) * 8 >= n_first + n_more \
            else None
        if verdicts is None or nodes.ndim != 2 or nodes.shape[1] != len(self.critic.low):
            log.warning("a saved hallucinated graph has nodes of shape %s or too few verdicts: the graph is built "
                        "afresh", nodes.shape)
            return None
        margins = saved.get(f"{SAVED_PREFIX}margins")  # absent in graphs saved before 2026-12-20
        margins = None if margins is None else np.unpackbits(margins.numpy()).astype(bool)
        return nodes.astype(np.float64), verdicts[:n_first], verdicts[n_first:], digest.tobytes(), margins

    def _judged_hops(self, saved: tuple[np.ndarray, np.ndarray, bytes] | None):
        """(pairs, verdicts, more pairs, their verdicts): the candidate hops between nodes, first the near ones,
        then the wider look from the nodes left with few (`_second_look`), and the critic's verdict on each —
        `saved`'s (verdicts, verdicts, SHA-256 of the candidates; None when these are other candidates), else
        judged now."""
        def judged(pairs: np.ndarray, bits: np.ndarray | None) -> np.ndarray | None:
            if bits is None:
                return self._accept(self.nodes[pairs[:, 0]], self.nodes[pairs[:, 1]])
            return bits if len(bits) == len(pairs) else None

        pairs = self._near(self.nodes, exclude_self=True)
        pairs = self._both_ways(pairs)
        ok = judged(pairs, None if saved is None else saved[0])
        if ok is None:
            return None
        more = self._second_look(self.nodes, pairs, ok)
        more = more[more[:, 0] != more[:, 1]]
        more = self._both_ways(more)
        more = more[~self._among(more, pairs)]  # a pair found from both ends is judged once
        more_ok = judged(more, None if saved is None else saved[1])
        digest = hashlib.sha256(pairs.astype(np.int64).tobytes() + more.astype(np.int64).tobytes()).digest()
        if more_ok is None or (saved is not None and digest != saved[2]):
            return None
        self._hops_digest = digest
        return pairs, ok, more, more_ok

    def _both_ways(self, pairs: np.ndarray) -> np.ndarray:
        """The (i, j) node pairs and their reverses, each once, sorted (as np.unique(axis=0) gives them, through
        one int64 key per pair: several times faster on 10⁶ pairs)."""
        n = len(self.nodes)
        keys = np.unique(np.concatenate([self._key(pairs[:, 0], pairs[:, 1]), self._key(pairs[:, 1], pairs[:, 0])]))
        return np.stack([keys // n, keys % n], 1).astype(pairs.dtype)

    def _key(self, i, j) -> np.ndarray:
        """One int64 per pair (i, j), j a node index: sorted keys are the pairs sorted by (i, j)."""
        return np.asarray(i, dtype=np.int64) * len(self.nodes) + j

    # ------------------------------------------------------------------ the nodes
    @torch.no_grad()
    def _hallucinate(self) -> np.ndarray:
        model, cfg = self.model, self.config
        gen = torch.Generator().manual_seed(cfg.seed)
        half = cfg.n_nodes // 2
        lo, hi = self.critic.low.double().numpy(), self.critic.high.double().numpy()
        if cfg.nodes == "uniform":
            u = torch.rand(cfg.n_nodes, len(lo), generator=gen, dtype=torch.float64).numpy()
            nodes = lo + u * (hi - lo)
            nodes[:, 2:] = np.where(u[:, 2:] > 0.5, hi[2:], 0.0)
            return nodes
        latent = model.latent
        if latent.discrete and model.config.variant == "causal" and cfg.uniform_transitions:
            # every transition T allows, in equal numbers: a rare transition (through a tunnel) is as well
            # represented as a common one, where sampling s' ~ T(s'|s) would almost never draw it
            allowed = torch.nonzero(latent.transition_matrix() > cfg.min_transition)
            pick = allowed[torch.arange(half) % len(allowed)]
            codes = latent.state_codes()
            s, s_next = codes[pick[:, 0]], codes[pick[:, 1]]
        elif latent.discrete:
            s = latent.state_codes()[torch.arange(half) % latent.num_states]
            s_next = (latent.sample_next(s, 1e-2, generator=gen) if model.config.variant == "causal"
                      else latent.sample_prior(half, gen))
        else:
            s, s_next = latent.sample_prior(half, gen), latent.sample_prior(half, gen)
        z = cfg.noise_scale * model.noise(half, gen)
        o, o_next = model.generator(z, s, s_next)
        out = [o, o_next]
        for _ in range(cfg.chain_steps):
            out.append(model.generator.step(z, out[-1], s, s_next))
        nodes = torch.cat([model.from_net(x) for x in out]).double().numpy()
        flags = self.critic.one_way.numpy()
        if flags.any():  # a one-way flag (the key) is off or on: G's value rounded to the nearer of the two
            high = self.critic.high.double().numpy()
            nodes[:, flags] = np.where(nodes[:, flags] > high[flags] / 2, high[flags], 0.0)
        inside = np.all((nodes[:, :2] >= lo[:2]) & (nodes[:, :2] <= hi[:2]), axis=1)  # the data's extent
        return nodes[inside]

    def _trust(self, a: np.ndarray, b: np.ndarray, from_real: bool | np.ndarray,
               to_real: bool | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """a, b with the `link_trust` part next to a real start (`from_real`) or goal (`to_real`) cut off (x, y
        only; a hop shorter than twice it keeps its middle point)."""
        trust = self.config.link_trust
        if trust <= 0:
            return a, b
        d = b[:, :2] - a[:, :2]
        length = np.linalg.norm(d, axis=1, keepdims=True)
        cut = np.minimum(trust, length / 2) / np.maximum(length, 1e-12) * d
        a, b = a.copy(), b.copy()
        a[:, :2] += cut * np.asarray(from_real, dtype=np.float64).reshape(-1, 1)
        b[:, :2] -= cut * np.asarray(to_real, dtype=np.float64).reshape(-1, 1)
        return a, b

    def _changed(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Whether each hop a → b changes a one-way dimension (picks up the key)."""
        flags = self.critic.one_way.numpy()
        return (np.abs(b[:, flags] - a[:, flags]) > 1e-6).any(1) if flags.any() else np.zeros(len(a), bool)

    def _change_cost(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The extra cost of each hop a → b (`ImaginedConfig.change_cost`; 0 for a hop that changes no flag)."""
        extra = np.zeros(len(a))
        changed = np.flatnonzero(self._changed(a, b))
        if self.config.change_cost > 0 and len(changed):
            p = self.critic.probability(a[changed], b[changed], spacing=self.config.spacing,
                                        change_margin=self.config.change_margin)
            extra[changed] = self.config.change_cost * (1.0 - p)
        return extra

    def _bar(self, a: np.ndarray, b: np.ndarray, link: bool | np.ndarray = False) -> np.ndarray:
        """The acceptance threshold of each hop a → b (a one-way change has its own; `link`: the hop links a start
        or goal)."""
        cfg = self.config
        changed = self._changed(a, b)
        move = np.where(link, cfg.threshold if cfg.link_threshold is None else cfg.link_threshold, cfg.threshold)
        return np.where(changed, cfg.change_threshold, move)

    def _accept(self, a: np.ndarray, b: np.ndarray, link: bool | np.ndarray = False) -> np.ndarray:
        return self.critic.probability(a, b, spacing=self.config.spacing,
                                       change_margin=self.config.change_margin) > self._bar(a, b, link)

    def _near(self, points: np.ndarray, exclude_self: bool = False, wide: bool = False) -> np.ndarray:
        """(point index, node index) pairs: each point's `neighbours` nearest nodes within the radius (`wide`:
        `sparse_neighbours` within `sparse_radius`)."""
        cfg = self.config
        k = (cfg.sparse_neighbours if wide else cfg.neighbours) + int(exclude_self)
        radius = self.radius * cfg.sparse_radius / cfg.radius if wide else self.radius
        dist, idx = self.tree.query(points[:, :2], k=min(k, len(self.nodes)), distance_upper_bound=radius)
        p = np.broadcast_to(np.arange(len(points))[:, None], idx.shape)
        keep = np.isfinite(dist) & ((p != idx) if exclude_self else True)
        return np.stack([p[keep], idx[keep]], 1)

    def _second_look(self, points: np.ndarray, tried: np.ndarray, ok: np.ndarray) -> np.ndarray:
        """(point index, node index) pairs of the wider look (`sparse_neighbours` within `sparse_radius`) from the
        points with fewer than `sparse_degree` accepted hops among the `tried` pairs, less the pairs tried."""
        if self.config.sparse_degree <= 0:
            return np.zeros((0, 2), dtype=np.int64)
        sparse = np.flatnonzero(np.bincount(tried[ok, 0], minlength=len(points)) < self.config.sparse_degree)
        more = self._near(points[sparse], wide=True)
        more[:, 0] = sparse[more[:, 0]]
        return more[~self._among(more, tried)]

    def _among(self, pairs: np.ndarray, of: np.ndarray) -> np.ndarray:
        """Whether each (i, j) of `pairs` is one of `of`."""
        return np.isin(self._key(pairs[:, 0], pairs[:, 1]), self._key(of[:, 0], of[:, 1]))

    def links(self, points: np.ndarray, outgoing: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(point index, node index, length) of the accepted hops between each point and the nodes near it."""
        def accepted(pairs: np.ndarray) -> np.ndarray:
            a, b = (points[pairs[:, 0]], self.nodes[pairs[:, 1]]) if outgoing else \
                (self.nodes[pairs[:, 1]], points[pairs[:, 0]])
            return self._accept(*self._trust(a, b, outgoing, not outgoing), link=True)

        first = self._near(points)
        ok = accepted(first)
        more = self._second_look(points, first, ok)
        p, q = np.concatenate([first[ok], more[accepted(more)]]).T
        a, b = (points[p], self.nodes[q]) if outgoing else (self.nodes[q], points[p])
        return p, q, np.linalg.norm(points[p, :2] - self.nodes[q, :2], axis=1) + 1e-9 + self._change_cost(a, b)

    def _accept_margin(self, a: np.ndarray, b: np.ndarray, link: bool | np.ndarray = False) -> np.ndarray:
        return self.critic.probability(a, b, spacing=self.config.spacing, margin=self.config.margin,
                                       change_margin=self.config.change_margin) > self._bar(a, b, link)

    def _base_graph(self) -> csr_matrix:
        """The (n, n) CSR matrix of the hops between nodes, made once; a hop that fails the margin check costs
        infinity there from then on (`_fail`), so that a click searches it as it is instead of rebuilding
        10⁵-10⁶ edges."""
        if self._csr is None:
            _, order, _ = self._edge_sort
            rows = self.edges[order, 0]
            indptr = np.searchsorted(rows, np.arange(len(self.nodes) + 1))
            data = np.where(self._margin_state[order] < 0, np.inf, self._length[order])
            self._csr = csr_matrix((data, self.edges[order, 1], indptr), shape=(len(self.nodes),) * 2)
        return self._csr

    def _fail(self, hops: np.ndarray) -> None:
        """Mark node hops (indices in `edges`) as failed the margin check: never searched again."""
        self._margin_state[hops] = -1
        if self._csr is not None:
            self._csr.data[self._edge_sort[2][hops]] = np.inf

    @cached_property
    def _edge_sort(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(sorted keys, order, position): the hops between nodes sorted by (from, to) as the CSR matrix holds
        them, and each hop's place in that order."""
        keys = self._key(self.edges[:, 0], self.edges[:, 1])
        order = np.argsort(keys, kind="stable")
        position = np.empty_like(order)
        position[order] = np.arange(len(order))
        return keys[order], order, position

    def _edge_index(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The index in `edges` of each hop u → v between nodes."""
        keys, order, _ = self._edge_sort
        return order[np.searchsorted(keys, self._key(u, v))]

    def plan(self, starts: np.ndarray, goals: np.ndarray) -> list[np.ndarray | None]:
        """Waypoints (m, obs_dim) from each start to its goal through hallucinated nodes, or None."""
        starts = np.asarray(starts, dtype=np.float64).reshape(-1, self.nodes.shape[1])
        goals = np.asarray(goals, dtype=np.float64).reshape(-1, self.nodes.shape[1])
        n, q, e = len(self.nodes), len(starts), len(self.edges)
        direct = ((np.linalg.norm(goals[:, :2] - starts[:, :2], axis=1) <= self.radius)
                  & self._accept(*self._trust(starts, goals, True, True), link=True))
        if self.config.margin > 0 and direct.any():
            direct[direct] = self._accept_margin(*self._trust(starts[direct], goals[direct], True, True), link=True)
        # Every start i is added to the node graph as node n + i with its links as a row; Dijkstra runs from the
        # starts over it, and goal i's distance is the best of (distance to a node it links + that link), so the
        # cached node graph is searched as it is. Hop h of the search: h < e a node hop (`edges[h]`), then the
        # start links, then the goal links.
        sp, sn, sl = self.links(starts, outgoing=True)
        gp, gn, gl = self.links(goals, outgoing=False)
        order = np.lexsort((sn, sp))  # the start links row by row, as CSR holds them; the goal links by goal
        sp, sn, sl = sp[order], sn[order], sl[order]
        start_keys = self._key(sp, sn)  # sorted
        order = np.lexsort((gn, gp))
        gp, gn, gl = gp[order], gn[order], gl[order]
        link_state = np.zeros(len(sp) + len(gp), dtype=np.int8)
        points = np.concatenate([self.nodes, starts, goals])
        hop_from = np.concatenate([sp + n, gn])  # each link's ends in `points`
        hop_to = np.concatenate([sn, gp + n + q])
        plans: list[np.ndarray | None] = [None] * q
        for i in np.flatnonzero(direct):
            plans[i] = np.stack([starts[i], goals[i]])
        todo = np.flatnonzero(~direct)
        rounds = self.config.repair_rounds if self.config.margin > 0 else 1
        for _ in range(rounds):
            if len(todo) == 0:
                break
            base, ok = self._base_graph(), link_state >= 0
            s_ok, g_ok = ok[:len(sp)], ok[len(sp):]
            rows = np.bincount(sp[s_ok], minlength=q)
            graph = csr_matrix((np.concatenate([base.data, sl[s_ok]]), np.concatenate([base.indices, sn[s_ok]]),
                                np.concatenate([base.indptr, base.indptr[-1] + np.cumsum(rows)])), shape=(n + q, n + q))
            dist, pred = dijkstra(graph, directed=True, indices=n + todo, return_predecessors=True)
            goal_links = np.flatnonzero(g_ok)
            by_goal = np.split(goal_links, np.searchsorted(gp[goal_links], np.arange(1, q)))  # gp is sorted
            paths, hops = {}, {}
            for row, i in enumerate(todo):
                links = by_goal[i]
                if len(links) == 0:
                    continue
                through = dist[row, gn[links]] + gl[links]
                best = int(np.argmin(through))
                if not np.isfinite(through[best]):
                    continue
                last = links[best]
                path, k = [n + q + i, int(gn[last])], int(pred[row, gn[last]])
                while k != -9999:
                    path.append(k)
                    if k == n + i:
                        break
                    k = int(pred[row, k])
                path = np.array(path[::-1])
                first = int(np.searchsorted(start_keys, self._key(i, path[1])))
                hops[i] = np.concatenate([[e + first], self._edge_index(path[1:-2], path[2:-1]),
                                          [e + len(sp) + last]])
                paths[i] = path
            state = np.concatenate([self._margin_state, link_state])
            new = (np.unique(np.concatenate([h[state[h] == 0] for h in hops.values()])) if hops
                   else np.zeros(0, dtype=np.int64))
            if len(new):
                node_hop = new < e
                u, v = np.empty_like(new), np.empty_like(new)
                u[node_hop], v[node_hop] = self.edges[new[node_hop]].T
                u[~node_hop], v[~node_hop] = hop_from[new[~node_hop] - e], hop_to[new[~node_hop] - e]
                a, b = self._trust(points[u], points[v], u >= n, v >= n)
                state[new] = (np.where(self._accept_margin(a, b, link=(u >= n) | (v >= n)), 1, -1)
                              if self.config.margin > 0 else 1)
                node_hops = new[node_hop]
                self._margin_state[node_hops] = state[node_hops]
                self._fail(node_hops[state[node_hops] < 0])
            link_state = state[e:]
            failed = []
            for i, path in paths.items():
                if (state[hops[i]] < 0).any():
                    failed.append(i)
                else:
                    plans[i] = points[path]
            todo = np.array(failed, dtype=np.int64)
        return plans
