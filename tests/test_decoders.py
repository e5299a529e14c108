"""Each of Causal InfoGAN's decoders alone (cigan.planning.decoders), on tiny walks, an untrained small model or a
stand-in graph, and the choice among them (`CausalInfoGAN.path_decoder`) on the shipped tunnels checkpoint."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from cigan.causal_infogan import CausalInfoGAN
from cigan.domains import make_domain
from cigan.errors import CiganError
from cigan.model.config import TrainConfig
from cigan.model.train import build_model
from cigan.planning.decoders import EdgePoints, GeneratedWaypoints, ImaginedPlans, RoutesWaypoints
from cigan.planning.routes import RoutesDecoder

TUNNELS = Path(__file__).resolve().parents[1] / "assets" / "models" / "tunnels-cigan"


@pytest.fixture(scope="module")
def routes() -> RoutesDecoder:
    """One walk along y = 0 from state 0 (x < 0.3) into state 1, a second one inside state 1; the training pairs are
    the walks' one-step moves."""
    walks = np.array([[[x, 0.0] for x in (0.0, 0.125, 0.25, 0.375, 0.5)],
                      [[x, 0.5] for x in (0.375, 0.5, 0.625, 0.75, 0.875)]])
    labels = (walks[..., 0] > 0.3).astype(int)
    pairs = (walks[:, :-1].reshape(-1, 2), walks[:, 1:].reshape(-1, 2), labels[:, :-1].ravel(), labels[:, 1:].ravel())
    return RoutesDecoder.from_walks(labels, walks, 2, pairs=pairs)


@pytest.fixture(scope="module")
def model():
    """A small untrained model (8 hidden units, binary latent): decoding needs G and D, not good ones."""
    return build_model(make_domain("tunnels"), TrainConfig(hidden=8, seed=0, critic_iterations=0)).eval()


STARTS, GOALS = np.array([[0.0, 0.0], [0.1, 0.0], [0.4, 0.0]]), np.array([[0.5, 0.0], [0.5, 0.1], [0.8, 0.5]])


def test_routes_waypoints_walk_each_path_through_real_observations(routes):
    plans = RoutesWaypoints(routes).decode([[0, 1], None, [1]], STARTS, GOALS)
    assert plans[1] is None
    np.testing.assert_array_equal(plans[0], [[0.0, 0.0], [0.0, 0.0], [0.125, 0.0], [0.25, 0.0], [0.25, 0.0],
                                             [0.375, 0.0], [0.375, 0.0], [0.5, 0.0], [0.5, 0.0]])
    # one path at a time (RoutesDecoder.waypoints), the same plans as the batched RoutesDecoder.decode
    batched = routes.decode([[0, 1], None, [1]], STARTS, GOALS)
    assert all(np.array_equal(a, b) for a, b in zip(plans[::2], batched[::2]))


def test_edge_points_are_the_means_of_each_edges_real_pairs(routes):
    plans = EdgePoints(routes).decode([[0, 1], [0], None], STARTS, GOALS)
    np.testing.assert_array_equal(plans[0], [[0.0, 0.0], [0.25, 0.0], [0.375, 0.0], [0.5, 0.0]])  # the one crossing
    np.testing.assert_array_equal(plans[1], [STARTS[1], GOALS[1]])  # one state: no edge to decode
    assert plans[2] is None


def _candidates(model, codes, k, seed, sequential):
    """Every candidate of the best-of-k, drawn as the decoder draws them, and its mean D logit."""
    with torch.no_grad():
        z = model.noise(k, torch.Generator().manual_seed(seed))
        c = codes.to(z.dtype).unsqueeze(1).expand(-1, k, -1)
        G, D = model.generator, model.discriminator
        if sequential:
            obs = [G.first(z, c[0], c[1])] + [None] * (len(codes) - 1)
            for j in range(len(codes) - 1):
                obs[j + 1] = G.step(z, obs[j], c[j], c[j + 1])
            pairs = list(zip(obs[:-1], obs[1:]))
            seq = torch.stack(obs, 1)
        else:
            pairs = [G(z, c[j], c[j + 1]) for j in range(len(codes) - 1)]
            seq = torch.stack([x for p in pairs for x in p], 1)
        score = torch.stack([D(a, b) for a, b in pairs], 1).mean(1)
    return model.from_net(seq).double().numpy(), score.numpy()


@pytest.mark.parametrize("sequential", [False, True], ids=["generator", "sequential"])
def test_generated_waypoints_are_the_best_of_n_samples_by_d(model, sequential):
    decoder = GeneratedWaypoints(model, 6, sequential=sequential, seed=5)
    path = [0, 3, 7]
    plans = decoder.decode([path, None], STARTS[:2], GOALS[:2])
    seq, score = _candidates(model, model.latent.state_codes()[path], 6, 5, sequential)
    assert plans[1] is None
    np.testing.assert_array_equal(plans[0], np.concatenate([STARTS[:1], seq[int(score.argmax())], GOALS[:1]]))
    assert len(plans[0]) == 2 + (3 if sequential else 4)  # the chain's 3 frames, or each of 2 edges' pair
    again = decoder.decode([path, None], STARTS[:2], GOALS[:2])  # each decode draws from `seed` afresh
    np.testing.assert_array_equal(again[0], plans[0])


def test_generated_waypoints_draw_along_the_paths_in_order(model):
    """The paths of one decode share one generator: the second path's z are the draws after the first's; a path
    of one state draws nothing and gets no waypoint."""
    decoder = GeneratedWaypoints(model, 4, seed=1)
    a, b, c = decoder.decode([[0, 1], [2], [1, 2]], STARTS, GOALS)
    np.testing.assert_array_equal(b, [STARTS[1], GOALS[1]])
    gen = torch.Generator().manual_seed(1)
    np.testing.assert_array_equal(a[1:-1], decoder.waypoints([0, 1], gen))
    np.testing.assert_array_equal(c[1:-1], decoder.waypoints([1, 2], gen))


def test_an_observation_of_a_state_is_the_first_generated_frame(model):
    decoder = GeneratedWaypoints(model, 4, seed=3)
    seq, score = _candidates(model, model.latent.state_codes()[[6, 6]], 4, 3, False)
    np.testing.assert_array_equal(decoder.observation_of(6), seq[int(score.argmax())][0])
    np.testing.assert_array_equal(decoder.observation_of(6), decoder.observation_of(6))


class StandInGraph:
    """A hallucinated graph's `plan`: the straight [start, midpoint, goal], recording what it was asked."""

    def __init__(self) -> None:
        self.asked: list[np.ndarray] = []

    def plan(self, starts, goals):
        self.asked.append(starts)
        return [np.stack([a, (a + b) / 2, b]) for a, b in zip(starts, goals)]


def test_imagined_plans_ask_the_graph_once_for_every_path_that_is_not_none():
    graph = StandInGraph()
    plans = ImaginedPlans(graph).decode([None, [0, 1], [1, 2]], STARTS, GOALS)
    assert plans[0] is None and len(graph.asked) == 1
    np.testing.assert_array_equal(graph.asked[0], STARTS[1:])
    np.testing.assert_array_equal(plans[2], [STARTS[2], (STARTS[2] + GOALS[2]) / 2, GOALS[2]])
    assert ImaginedPlans(graph).decode([None], STARTS[:1], GOALS[:1]) == [None] and len(graph.asked) == 1


def test_causal_infogan_decodes_with_the_decoder_its_options_name():
    shipped = CausalInfoGAN.load(TUNNELS, make_domain("tunnels"), protocol="data")
    for decoder, cls in (("routes", RoutesWaypoints), ("edges", EdgePoints), ("generator", GeneratedWaypoints)):
        assert type(shipped.with_params(decoder=decoder).path_decoder()) is cls
    assert shipped.with_params(decoder="sequential").path_decoder().sequential
    imagined = shipped.with_params(protocol="imagined")
    imagined.hallucinated_ = StandInGraph()  # a graph set from outside (as the benchmarks do) is the one used
    assert imagined.path_decoder().graph is imagined.hallucinated_
    no_tables = shipped.with_params(decoder="edges")
    no_tables.routes_ = None
    with pytest.raises(CiganError, match="planning tables"):
        no_tables.path_decoder()
