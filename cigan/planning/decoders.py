"""Causal InfoGAN's decoders: an abstract plan (a state path, a code sequence, or the imagined planner's [start, goal])
with its start and goal → waypoints. Each is a small class with one `decode(paths, starts, goals)`, giving one
(m, d) plan per path, from the real start to the real goal, and None where the path is None ("no plan");
`cigan.causal_infogan.CausalInfoGAN.decode` picks one by its graph and decoder names. Why these decoders and
their defaults: docs/decisions.md.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable, Protocol, Sequence

import numpy as np
import torch

if TYPE_CHECKING:
    from cigan.model.model import CausalInfoGANModel
    from cigan.planning.imagined import HallucinatedGraph
    from cigan.planning.routes import RoutesDecoder

__all__ = ["PathDecoder", "RoutesWaypoints", "EdgePoints", "GeneratedWaypoints", "ImaginedPlans"]

Paths = Sequence["Sequence | np.ndarray | None"]


class PathDecoder(Protocol):
    def decode(self, paths: Paths, starts: np.ndarray, goals: np.ndarray) -> list[np.ndarray | None]:
        """One plan (m, d) per path from its start to its goal; None for a None path."""


def _framed(paths: Paths, starts: np.ndarray, goals: np.ndarray,
            between: Callable[[Sequence, np.ndarray, np.ndarray], np.ndarray]) -> list[np.ndarray | None]:
    """For each path in order, its start, `between(path, start, goal)` (the waypoints strictly between) and its
    goal; None stays None."""
    starts, goals = np.asarray(starts, dtype=np.float64), np.asarray(goals, dtype=np.float64)
    return [None if p is None else np.concatenate([starts[i:i + 1], between(p, starts[i], goals[i]), goals[i:i + 1]])
            for i, p in enumerate(paths)]


class RoutesWaypoints:
    """decoder="routes": each planned edge's real crossing and, inside each state, a route through the state's real
    observations (`RoutesDecoder.waypoints`, one path at a time)."""

    def __init__(self, routes: RoutesDecoder) -> None:
        self.routes = routes

    def decode(self, paths: Paths, starts: np.ndarray, goals: np.ndarray) -> list[np.ndarray | None]:
        return _framed(paths, starts, goals, lambda p, a, b: self.routes.waypoints(list(p), a, b))


class EdgePoints:
    """decoder="edges": for each planned edge s → s', the means of the real o and o' of the training pairs labelled
    (s, s') (`RoutesDecoder.edge_points`). Waypoints: start, exit₁, entry₁, …, goal."""

    def __init__(self, routes: RoutesDecoder) -> None:
        self.routes = routes

    def decode(self, paths: Paths, starts: np.ndarray, goals: np.ndarray) -> list[np.ndarray | None]:
        return _framed(paths, starts, goals, lambda p, a, b: self.routes.edge_points(list(p)))


class GeneratedWaypoints:
    """decoder="generator": with one z per candidate plan, each edge decoded as the generated pair G(z, s, s')
    (exit, entry); decoder="sequential" (`sequential=True`): the paper's chain o₁ = G1(z, s₁, s₂),
    o_{t+1} = G2(z, o_t, s_t, s_{t+1}). Either way the best of `n_samples` z by the mean discriminator logit (the
    paper's best-of-K by D).

    A path is a state path (discrete latents) or a code sequence (m, dim) (the continuous latent's interpolation).
    Decoding draws z from a generator seeded with `seed` at each `decode`, the paths in order, so a model always
    decodes the same paths the same way."""

    def __init__(self, model: CausalInfoGANModel, n_samples: int, *, sequential: bool = False, seed: int = 0) -> None:
        self.model = model
        self.n_samples = n_samples
        self.sequential = sequential
        self.seed = seed

    def decode(self, paths: Paths, starts: np.ndarray, goals: np.ndarray) -> list[np.ndarray | None]:
        gen = torch.Generator().manual_seed(self.seed)
        return _framed(paths, starts, goals, lambda p, a, b: self.waypoints(p, gen))

    def waypoints(self, path: Sequence | np.ndarray, gen: torch.Generator) -> np.ndarray:
        """The generated waypoints of one path (none for a path of one state)."""
        model = self.model
        if model.latent.discrete:
            if len(path) == 1:
                return np.zeros((0, model.obs_dim))
            return self.generate(model.latent.state_codes()[list(path)], gen)
        return self.generate(torch.as_tensor(np.asarray(path), dtype=torch.float32), gen)

    def observation_of(self, state: int) -> np.ndarray:
        """An observation of `state` (for a state no training observation has: the routes and edges decoders'
        `missing`): the first generated frame for the codes (state, state), z drawn afresh from `seed`."""
        codes = self.model.latent.state_codes()[[state, state]]
        return self.generate(codes, torch.Generator().manual_seed(self.seed))[0]

    @torch.no_grad()
    def generate(self, codes: torch.Tensor, gen: torch.Generator) -> np.ndarray:
        """Waypoints for a code sequence (m, dim), m ≥ 2: best of n_samples z by the mean D logit."""
        model = self.model
        G, D = model.generator, model.discriminator
        k, m = self.n_samples, codes.shape[0]
        z = model.noise(k, gen)  # one z per candidate plan, fixed along it
        c = codes.to(z.dtype)
        if self.sequential:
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


class ImaginedPlans:
    """graph="hallucinated" (the imagined protocol's planner): no abstract search, each path is just [start, goal];
    the plan is the route the hallucinated graph finds among G's samples (`HallucinatedGraph.plan`), all the plans
    of a batch at once."""

    def __init__(self, graph: HallucinatedGraph) -> None:
        self.graph = graph

    def decode(self, paths: Paths, starts: np.ndarray, goals: np.ndarray) -> list[np.ndarray | None]:
        starts, goals = np.asarray(starts, dtype=np.float64), np.asarray(goals, dtype=np.float64)
        todo = [i for i, p in enumerate(paths) if p is not None]
        found = self.graph.plan(starts[todo], goals[todo]) if todo else []
        out: list[np.ndarray | None] = [None] * len(paths)
        for i, plan in zip(todo, found):
            out[i] = plan
        return out
