"""Shared test set-up: a Hypothesis profile, session-wide domains (each caches its horizon and visibility
graphs, so each is built once per test session), and a one-thread torch fixture."""

from __future__ import annotations

import functools

import pytest
from hypothesis import settings

from cigan.domains import make_domain

# No example database and derandomised runs, so that a failure reproduces on every machine and a strict xfail
# stays strict.
settings.register_profile("cigan-tests", database=None, derandomize=True)
settings.load_profile("cigan-tests")


@functools.cache
def _domain(name: str):
    return make_domain(name)


@pytest.fixture(scope="session")
def get_domain():
    """A cached make_domain: get_domain("tunnels") builds the domain once per session."""
    return _domain


@pytest.fixture(scope="session")
def tunnels():
    return _domain("tunnels")


@pytest.fixture(scope="session")
def door_key():
    return _domain("door-key")


@pytest.fixture(scope="session")
def rescaled_door_key():
    return _domain("rescaled-door-key")


@pytest.fixture(scope="session")
def serpentine():
    return _domain("maze:serpentine")


@pytest.fixture(scope="module")
def one_torch_thread():
    """torch on one CPU thread for a module (the image models' tests: timings stay comparable on 2 cores)."""
    import torch

    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)
