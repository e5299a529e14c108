"""Planning through a graph of imagined rope frames (Hallucinative Topological Memory, Liu et al. 2020), the
imagined-protocol counterpart of the replay graph (`cigan.rope.replay`): no training frame is read at plan time.

Nodes are frames the generator draws: G(z, s) for `n_nodes` codes s from the prior (one z each), plus, per task,
the generated start and goal — G at the encoder's codes of the real start and goal images, the frames a plan
must begin and end with. Edges are the causal classifier's one-poke test on each node's `neighbours` nearest
nodes in pixel space (`RopeReplayGraph` does the scoring and the hop-bounded search). A plan is the cheapest
path of at most n_frames - 1 hops from the generated start to the generated goal, its frames repeated evenly to
n_frames; where none exists, the straight line in latent space (the paper's plan) stands in, and the plan says so.

Why beside the straight line: a line between two codes passes wherever the code space leads, through regions G
draws badly; a path through imagined frames can go round them, as long as the classifier's edges are right.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from cigan.errors import CiganError
from cigan.rope.replay import RopeReplayGraph


@dataclass
class _Frames:
    """The part of the RopeData contract that RopeReplayGraph.fit reads, for frames without runs."""

    frames: np.ndarray

    def pairs(self, k: int = 1) -> np.ndarray:
        return np.zeros((0, 2), np.int64)


class HallucinatedRopeGraph:
    """Paths through frames a rope model imagines (see the module docstring).

    Args:
        abstraction: a fitted `cigan.rope.model.RopeAbstraction` (its encoder encodes the start and goal images).
        classifier: the causal classifier (`pair_scores`).
        n_nodes: prior codes drawn as nodes.
        neighbours, min_score: candidate edges per node (pixel space) and the least classifier score of an edge.
        seed: seeds the codes and noise.
    """

    def __init__(self, abstraction, classifier, *, n_nodes: int = 3000, neighbours: int = 8, min_score: float = 0.5,
                 seed: int = 0) -> None:
        if n_nodes < 1:
            raise CiganError(f"n_nodes must be ≥ 1, got {n_nodes}")
        self.abstraction, self.classifier = abstraction, classifier
        self.n_nodes, self.neighbours, self.min_score, self.seed = n_nodes, neighbours, min_score, seed

    def _model(self):
        model = getattr(self.abstraction, "model_", None)
        if model is None:
            raise CiganError("the rope model is not fitted: fit it or load it (RopeAbstraction.load) first")
        return model

    @torch.no_grad()
    def _draw(self, s: torch.Tensor, z: torch.Tensor) -> np.ndarray:
        G = self._model().generator
        was = G.training
        G.eval()
        try:
            frames = torch.cat([G.first(z[i:i + 512], s[i:i + 512], s[i:i + 512])[:, 0]
                                for i in range(0, len(s), 512)])
            # the nodes are the frames a plan would show (the classifier's edges and the check see the same ones)
            return self.abstraction.finish(frames).numpy().astype(np.float32)
        finally:
            G.train(was)

    def plan_frames(self, start_frames: np.ndarray, goal_frames: np.ndarray, n_frames: int = 10,
                    codes: dict | None = None) -> tuple[np.ndarray, dict]:
        """Plans (n, n_frames, 64, 64) for start / goal images (n, 64, 64), and what happened: per task whether a
        graph path was found (else the straight line stands in) and its hops; the graph's size and edges.
        `codes`: the images' encodings (`encode_full` of the starts then the goals) when the caller has them (the
        latent search costs seconds an image); else they are encoded here."""
        model = self._model()
        n = len(start_frames)
        if len(goal_frames) != n:
            raise CiganError(f"{n} start images but {len(goal_frames)} goal images")
        if codes is None:
            codes = self.abstraction.encode_full(np.concatenate([start_frames, goal_frames]))
        elif any(k not in codes or len(codes[k]) != 2 * n for k in ("s", "z")):
            raise CiganError(f"codes must hold 's' and 'z' for the {n} starts then the {n} goals ({2 * n} rows), "
                             f"got {', '.join(f'{k}: {len(v)}' for k, v in codes.items()) or 'none'}")
        gen = torch.Generator().manual_seed(self.seed)
        s = model.latent.sample_prior(self.n_nodes, gen)
        z = model.noise(self.n_nodes, gen)
        ends_s, ends_z = codes["s"], codes["z"]
        frames = self._draw(torch.cat([s, ends_s]), torch.cat([z, ends_z]))
        graph = RopeReplayGraph(self.classifier, neighbours=self.neighbours, min_score=self.min_score,
                                consecutive=False).fit(_Frames(frames))
        starts = self.n_nodes + np.arange(n)
        goals = self.n_nodes + n + np.arange(n)
        paths = graph.plan(starts, goals, max_hops=max(n_frames - 1, 1))
        # the stand-in is the model's own straight line, decoded as its plans are (the encoded noise path when the
        # model plans with it: decode() alone would draw the best of K noise samples, another plan)
        line = self.abstraction.decode_scored(self.abstraction.plan(ends_s[:n].numpy(), ends_s[n:].numpy()),
                                              self.abstraction.noise_ends(codes, n))[0]
        plans, found, hops = [], [], []
        for k, p in enumerate(paths):
            if p is None:
                plans.append(np.asarray(line[k], np.float32))
                found.append(False)
                hops.append(None)
                continue
            idx = np.asarray(p, np.int64)[np.round(np.linspace(0, len(p) - 1, n_frames)).astype(int)]
            plans.append(frames[idx])
            found.append(True)
            hops.append(len(p) - 1)
        info = {**graph.stats_, "n_nodes": self.n_nodes, "neighbours": self.neighbours, "min_score": self.min_score,
                "found": found, "hops": hops}
        return np.stack(plans), info
