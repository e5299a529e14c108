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
import json
import logging
from collections import OrderedDict
from dataclasses import asdict, dataclass, replace

import numpy as np
import torch
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from cigan.planning import graph_extras
from cigan.planning.edge_checks import EdgeChecks
from cigan.planning.graph_extras import SAVED_PREFIX
from cigan.planning.hop_judge import HopJudge
from cigan.planning.imagined_nodes import hallucinate
from cigan.planning.node_pairs import NodePairs, pair_keys

__all__ = ["ImaginedConfig", "HallucinatedGraph", "LINK_FIELDS", "SAVED_PREFIX"]

log = logging.getLogger(__name__)

START_LINKS_KEPT = 8
"""Start batches whose links `HallucinatedGraph.prepare_starts` remembers (a start per open tab, say)."""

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
    """The nodes and accepted hops for one trained model; `plan` answers start/goal batches. Composes the nodes
    (`cigan.planning.imagined_nodes`), the candidate hops (`NodePairs`), the verdict on each hop (`HopJudge`), the
    searched matrix with its margin checks (`EdgeChecks`) and the saved form (`cigan.planning.graph_extras`)."""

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
        self.judge = HopJudge(config, critic)
        self.radius = float(critic.hop) * config.radius
        found = graph_extras.read(saved, self._graph_config(), len(critic.low)) if saved else None
        self.nodes = hallucinate(model, critic, config) if found is None else found.nodes
        self.nearby = NodePairs(self.nodes, self.radius, config)
        hops = self._judged_hops(found)
        if hops is None:  # the saved verdicts are of other candidate hops (another scipy's neighbour search?)
            log.warning("a saved hallucinated graph's hop verdicts do not fit the hops found again from its nodes: "
                        "its hops are judged afresh")
            hops, found = self._judged_hops(None), None
        pairs, ok, more, more_ok, self._hops_digest = hops
        self._verdict_bits = (ok, more_ok)
        self.edges = np.concatenate([pairs[ok], more[more_ok]])
        cost = self.judge.cost(self.nodes[self.edges[:, 0]], self.nodes[self.edges[:, 1]])
        self.checks = EdgeChecks(self.edges, cost, len(self.nodes), None if found is None else found.margins)
        self._start_links: OrderedDict[bytes, tuple] = OrderedDict()  # `prepare_starts`: (p, q, cost, passed)

    def relinked(self, config: ImaginedConfig) -> "HallucinatedGraph":
        """This graph's nodes and edges under `config`, which may differ from this graph's only in LINK_FIELDS (the
        links of starts and goals are made per `plan` call); the margin checks start afresh, as in a new graph."""
        if replace(config, **{f: getattr(self.config, f) for f in LINK_FIELDS}) != self.config:
            raise ValueError(f"relinked: only {', '.join(LINK_FIELDS)} may differ from the graph's config")
        graph = copy.copy(self)
        graph.config, graph.judge, graph.checks = config, HopJudge(config, self.critic), self.checks.fresh()
        graph._start_links = OrderedDict()  # links under the new config
        return graph

    def check_margins(self, chunk: int = 65536) -> None:
        """Run the margin check (`ImaginedConfig.margin`) of every edge not checked yet, so that `to_extras`
        saves them all and a plan call searches once instead of checking the hops of each candidate path (on the
        shipped models, 2-5 searches and 20-40 ms of critic calls per click). The result is what lazy checking
        converges to: the shortest path among the hops that pass both checks (only a pair that exhausted
        `repair_rounds` differs: it gets its plan instead of "no plan")."""
        if self.config.margin <= 0:
            return
        todo = self.checks.pending()
        for s in range(0, len(todo), chunk):
            h = todo[s:s + chunk]
            self.checks.record(h, self.judge.accept_margin(self.nodes[self.edges[h, 0]], self.nodes[self.edges[h, 1]]))

    # ------------------------------------------------------------------ saved graphs
    def _graph_config(self) -> str:
        """The config fields the nodes and edges depend on (all but LINK_FIELDS), as JSON."""
        return json.dumps({k: v for k, v in asdict(self.config).items() if k not in LINK_FIELDS}, sort_keys=True)

    def to_extras(self) -> dict[str, torch.Tensor]:
        """This graph as checkpoint extras (`cigan.planning.graph_extras`), each edge's margin check with them once
        all are made (`check_margins`)."""
        state = self.checks.state
        margins = state > 0 if self.config.margin > 0 and len(self.edges) and not (state == 0).any() else None
        return graph_extras.to_extras(self._graph_config(), self.nodes, *self._verdict_bits, self._hops_digest,
                                      margins)

    def _judged_hops(self, saved: graph_extras.SavedGraph | None):
        """(pairs, verdicts, more pairs, their verdicts, SHA-256 of both pairs): the candidate hops between nodes
        (`NodePairs.node_pairs`, then `wider_node_pairs`) and the critic's verdict on each — `saved`'s, else judged
        now; None when `saved`'s verdicts are of other candidates."""
        def judged(pairs: np.ndarray, bits: np.ndarray | None) -> np.ndarray | None:
            if bits is None:
                return self.judge.accept(self.nodes[pairs[:, 0]], self.nodes[pairs[:, 1]])
            return bits if len(bits) == len(pairs) else None

        pairs = self.nearby.node_pairs()
        ok = judged(pairs, None if saved is None else saved.ok)
        if ok is None:
            return None
        more = self.nearby.wider_node_pairs(pairs, ok)
        more_ok = judged(more, None if saved is None else saved.more_ok)
        digest = graph_extras.hops_digest(pairs, more)
        if more_ok is None or (saved is not None and digest != saved.digest):
            return None
        return pairs, ok, more, more_ok, digest

    # ------------------------------------------------------------------ plans
    def links(self, points: np.ndarray, outgoing: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(point index, node index, cost) of the accepted hops between each point and the nodes near it."""
        def accepted(pairs: np.ndarray) -> np.ndarray:
            return self.judge.accept(*self._link_hops(points, pairs[:, 0], pairs[:, 1], outgoing, trusted=True),
                                     link=True)

        first = self.nearby.near(points)
        ok = accepted(first)
        more = self.nearby.second_look(points, first, ok)
        found = np.concatenate([first[ok], more[accepted(more)]])
        return found[:, 0], found[:, 1], self.judge.cost(*self._link_hops(points, found[:, 0], found[:, 1], outgoing))

    def _link_hops(self, points: np.ndarray, p: np.ndarray, q: np.ndarray, outgoing: bool,
                   trusted: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The hops point p → node q (outgoing) or node q → point p, cut by `HopJudge.trust` at the real end when
        `trusted` (as the critic judges them)."""
        a, b = (points[p], self.nodes[q]) if outgoing else (self.nodes[q], points[p])
        return self.judge.trust(a, b, outgoing, not outgoing) if trusted else (a, b)

    def prepare_starts(self, starts: np.ndarray) -> None:
        """Link `starts` to the nodes and margin-check those links now, remembered for the last START_LINKS_KEPT
        start batches: the explorer does it on the start click (`CausalInfoGAN.prepare_start`), so that the goal
        click links only the goal and never searches a start link that fails the margin check."""
        starts = np.asarray(starts, dtype=np.float64).reshape(-1, self.nodes.shape[1])
        key = starts.tobytes()
        if key in self._start_links:
            return
        p, q, cost = self.links(starts, outgoing=True)
        passed = (None if self.config.margin <= 0 else
                  self.judge.accept_margin(*self._link_hops(starts, p, q, True, trusted=True), link=True))
        found = (p, q, cost, passed)
        for a in found:  # shared by later plans: read-only
            if a is not None:
                a.flags.writeable = False
        self._start_links[key] = found  # tabs share the graph: each step here is one atomic dict operation
        while len(self._start_links) > START_LINKS_KEPT:
            self._start_links.popitem(last=False)

    def plan(self, starts: np.ndarray, goals: np.ndarray) -> list[np.ndarray | None]:
        """Waypoints (m, obs_dim) from each start to its goal through hallucinated nodes, or None."""
        starts = np.asarray(starts, dtype=np.float64).reshape(-1, self.nodes.shape[1])
        goals = np.asarray(goals, dtype=np.float64).reshape(-1, self.nodes.shape[1])
        n, q, e = len(self.nodes), len(starts), len(self.edges)
        direct = np.linalg.norm(goals[:, :2] - starts[:, :2], axis=1) <= self.radius
        if direct.any():  # the critic only for pairs within one hop (a far pair's long segment costs the most)
            direct[direct] = self.judge.accept(*self.judge.trust(starts[direct], goals[direct], True, True), link=True)
        if self.config.margin > 0 and direct.any():
            direct[direct] = self.judge.accept_margin(*self.judge.trust(starts[direct], goals[direct], True, True),
                                                      link=True)
        # Every start i is added to the node graph as node n + i with its links as a row; Dijkstra runs from the
        # starts over it, and goal i's distance is the best of (distance to a node it links + that link), so the
        # cached node graph is searched as it is. Hop h of the search: h < e a node hop (`edges[h]`), then the
        # start links, then the goal links.
        # A prepared start's links come with their margin checks (`prepare_starts`), so a start link that fails it
        # is never searched; any other link's is made when a found path uses it (most goals link many nodes).
        prepared = self._start_links.get(starts.tobytes())
        sp, sn, sl, s_pass = prepared if prepared is not None else (*self.links(starts, outgoing=True), None)
        gp, gn, gl = self.links(goals, outgoing=False)
        order = np.lexsort((sn, sp))  # the start links row by row, as CSR holds them; the goal links by goal
        sp, sn, sl = sp[order], sn[order], sl[order]
        s_pass = None if s_pass is None else s_pass[order]
        start_keys = pair_keys(sp, sn, n)  # sorted
        order = np.lexsort((gn, gp))
        gp, gn, gl = gp[order], gn[order], gl[order]
        link_state = np.zeros(len(sp) + len(gp), dtype=np.int8)
        if s_pass is not None:
            link_state[:len(sp)] = np.where(s_pass, 1, -1)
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
            base, ok = self.checks.matrix(), link_state >= 0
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
                first = int(np.searchsorted(start_keys, pair_keys(i, path[1], n)))
                hops[i] = np.concatenate([[e + first], self.checks.index(path[1:-2], path[2:-1]),
                                          [e + len(sp) + last]])
                paths[i] = path
            state = np.concatenate([self.checks.state, link_state])
            new = (np.unique(np.concatenate([h[state[h] == 0] for h in hops.values()])) if hops
                   else np.zeros(0, dtype=np.int64))
            if len(new):
                node_hop = new < e
                u, v = np.empty_like(new), np.empty_like(new)
                u[node_hop], v[node_hop] = self.edges[new[node_hop]].T
                u[~node_hop], v[~node_hop] = hop_from[new[~node_hop] - e], hop_to[new[~node_hop] - e]
                a, b = self.judge.trust(points[u], points[v], u >= n, v >= n)
                state[new] = (np.where(self.judge.accept_margin(a, b, link=(u >= n) | (v >= n)), 1, -1)
                              if self.config.margin > 0 else 1)
                node_hops = new[node_hop]
                self.checks.record(node_hops, state[node_hops] > 0)
            link_state = state[e:]
            failed = []
            for i, path in paths.items():
                if (state[hops[i]] < 0).any():
                    failed.append(i)
                else:
                    plans[i] = points[path]
            todo = np.array(failed, dtype=np.int64)
        return plans
