"""Causal InfoGAN's planning options alone (`cigan.planning.options`): protocol defaults, which options go
together, the saved options' kinds."""

from __future__ import annotations

import pytest

from cigan.errors import CiganError
from cigan.names import DECODERS, GRAPHS
from cigan.planning.options import (SAVED_KINDS, changed_protocol, check_options, check_saved, check_variant,
                                    protocol_options)


def test_a_protocol_sets_the_graph_and_decoder_unless_given():
    assert check_options("data", None, None) == ("data", "routes")
    assert check_options("imagined", None, None) == ("hallucinated", "generator")
    assert check_options("data", "model", "edges") == ("model", "edges")
    assert protocol_options("data")["graph"] in GRAPHS and protocol_options("imagined")["decoder"] in DECODERS


@pytest.mark.parametrize("args,words", [
    (("bogus", None, None), "protocol must be one of"),
    (("data", "bogus", None), "graph must be one of"),
    (("data", None, "bogus"), "decoder must be one of"),
    (("imagined", "data", None), "protocol 'imagined' plans with the networks only"),
    (("imagined", None, "routes"), "read the training data"),
])
def test_options_that_cannot_go_together_are_named(args, words):
    with pytest.raises(CiganError, match=words):
        check_options(*args)


def test_the_model_graph_needs_the_causal_variant():
    check_variant("data", "model", "causal")
    check_variant("data", "data", "infogan")
    with pytest.raises(CiganError, match="variant 'infogan' has none"):
        check_variant("data", "model", "infogan")


def test_a_change_of_protocol_brings_its_own_graph_and_decoder():
    assert changed_protocol("data", {"protocol": "imagined"}) == {"graph": None, "decoder": None,
                                                                  "protocol": "imagined"}
    assert changed_protocol("data", {"protocol": "imagined", "decoder": "sequential"})["decoder"] == "sequential"
    assert changed_protocol("data", {"protocol": "data", "epsilon": 0.1}) == {"protocol": "data", "epsilon": 0.1}


@pytest.mark.parametrize("planning,words", [
    ({"epsilon": "big"}, "field 'meta.planning.epsilon' must be a number in \\(0, 1\\], got 'big' \\(str\\)"),
    ({"epsilon": 0}, "must be a number in \\(0, 1\\]"),
    ({"count_self": 1}, "must be true or false"),
    ({"n_samples": 0}, "must be an integer from 1 to 4096"),
    ({"route_radius": -1.0}, "must be a finite number > 0"),
    ({"graph": 3}, "must be a string"),
    ({"restarts": 3}, "is not a planning option"),
])
def test_saved_options_are_checked_by_kind(planning, words):
    with pytest.raises(CiganError, match=words):
        check_saved(planning, "'ckpt/config.json'")


def test_the_saved_kinds_are_the_plan_params():
    from cigan.causal_infogan import CausalInfoGAN

    assert CausalInfoGAN.PLAN_PARAMS == tuple(SAVED_KINDS)
    check_saved({k: v for k, v in CausalInfoGAN(None).planning_options.items()}, "here")
