"""The one interface that Causal InfoGAN and every baseline implement: fit / encode / plan / decode.

The evaluation harness and the explorer talk only to this interface, so comparing two methods is one line.
Following scikit-learn's estimator contract, the constructor stores its arguments unchanged (no checks, no
state), `fit` checks them and sets the learned attributes (ending in `_`), `get_params` reads the parameters
back by the constructor's signature, and `with_params` gives a fitted model with other plan-time parameters
without fitting again.

Besides planning, the interface says what else a fitted model can give, for the explorer and the fit cache:
`transition_graph` (the abstract graph it plans over), `state_centres`, `embedding` (coordinates for the latent
view) and `fitted_state` / `from_fitted_state` (its fit as plain arrays). Each returns None where a method has no
such thing.
"""

from __future__ import annotations

import inspect
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, ClassVar, Sequence, TypeVar

import numpy as np

from cigan.data import Dataset
from cigan.domains import PlanarDomain
from cigan.errors import CiganError
from cigan.names import MethodFamily

if TYPE_CHECKING:
    from cigan.planning import TransitionGraph

A = TypeVar("A", bound="Abstraction")


class Abstraction(ABC):
    """A learned map from observations to abstract states, with planning in the abstract space."""

    domain: PlanarDomain

    PLAN_PARAMS: ClassVar[tuple[str, ...]] = ()
    """Constructor parameters that only change how a fitted model plans: `with_params` may change them."""
    FAMILY: ClassVar[MethodFamily | None] = None
    """Which kind of method this is (`cigan.names.MethodFamily`): "generative" plans through a generator (its
    decoders sample noise; the imagined protocol hallucinates observations), "cluster" over clusters of
    observations, "data-reference" over the training observations themselves. None: none of these."""

    # ------------------------------------------------------------------ parameters
    @classmethod
    def param_names(cls) -> tuple[str, ...]:
        """The constructor's parameters after `domain`, by its signature. A `**kwargs` that the constructor hands
        on to its base class's adds the base's parameters (the baselines' shared ones)."""
        names: list[str] = []
        for klass in cls.__mro__:
            if "__init__" not in vars(klass) or klass is Abstraction or klass is object:
                continue
            params = list(inspect.signature(klass.__init__).parameters.values())[1:]  # self
            names += [p.name for p in params if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)
                      and p.name not in names]
            if not any(p.kind == p.VAR_KEYWORD for p in params):
                break
        return tuple(n for n in names if n != "domain")

    def get_params(self) -> dict:
        """The constructor's arguments as given, by name (`param_names`); `domain` is left out."""
        return {name: getattr(self, name) for name in self.param_names()}

    def with_params(self: A, **changes) -> A:
        """This fitted model with other plan-time parameters (`PLAN_PARAMS`), sharing what fit learned; any other
        parameter changes what fit learns, so it is refused (CiganError naming it). Unchanged values pass."""
        params = self.get_params()
        unknown = sorted(set(changes) - set(params))
        if unknown:
            raise CiganError(f"{type(self).__name__} has no parameter {', '.join(map(repr, unknown))}; expected "
                             f"one of {', '.join(params)}")
        refit = [k for k, v in changes.items() if k not in self.PLAN_PARAMS and not _same(v, params[k])]
        if refit:
            raise CiganError(f"{', '.join(map(repr, refit))} changes what {type(self).__name__}.fit learns, so it "
                             f"needs a new fit (with_params changes only {', '.join(self.PLAN_PARAMS) or 'nothing'})")
        if not self.is_fitted():
            raise CiganError(f"this {type(self).__name__} is not fitted yet: call fit(data) first")
        return self._replan({**params, **changes})

    def with_options(self: A, **changes) -> A:
        """Another name for `with_params`, for older callers."""
        return self.with_params(**changes)

    def _replan(self: A, params: dict) -> A:
        """A new model made with `params` that shares this one's fit; subclasses rebuild what a plan-time
        parameter feeds. The default carries every learned attribute over unchanged."""
        new = type(self)(self.domain, **params)
        for key, value in vars(self).items():
            if key.endswith("_") and not key.startswith("_"):
                setattr(new, key, value)
        return new

    @property
    def planning_decoder(self) -> str | None:
        """The decoder `decode` uses (its `decoder` parameter); None for a method without a choice of decoder."""
        return self.get_params().get("decoder")

    def is_fitted(self) -> bool:
        """True once fit (or a loader) has set the learned attributes."""
        return any(k.endswith("_") and not k.startswith("_") for k in vars(self))

    # ------------------------------------------------------------------ the four steps
    @abstractmethod
    def fit(self, data: Dataset) -> "Abstraction":
        """Learn the abstraction from the domain's training data. Returns self."""

    @abstractmethod
    def encode(self, obs: np.ndarray) -> np.ndarray:
        """Abstract states of observations (n, obs_dim): integer ids for discrete abstractions."""

    @abstractmethod
    def plan(self, s_start: np.ndarray, s_goal: np.ndarray) -> list[Sequence | None]:
        """For each pair of abstract states, a sequence of abstract states from start to goal, or None."""

    @abstractmethod
    def decode(self, paths: list[Sequence | None], starts: np.ndarray, goals: np.ndarray) -> list[np.ndarray | None]:
        """Turn abstract plans into observation waypoints (m, obs_dim) that begin at the start and end at the goal."""

    def prepare_start(self, start: np.ndarray) -> None:
        """Do now what a plan from `start` (obs_dim,) can reuse once its goal is known (the explorer calls it on a
        start click, so that the goal click answers sooner); plans are the same with or without it."""

    def plan_observations(self, starts: np.ndarray, goals: np.ndarray) -> list[np.ndarray | None]:
        """encode → plan → decode for a batch of start/goal observations."""
        starts = np.asarray(starts, dtype=np.float64)
        goals = np.asarray(goals, dtype=np.float64)
        return self.decode(self.plan(self.encode(starts), self.encode(goals)), starts, goals)

    # ------------------------------------------------------------------ capabilities (None: this method has none)
    def transition_graph(self) -> "TransitionGraph | None":
        """The graph over discrete abstract states that `plan` searches, or None (no such graph)."""
        return None

    def state_centres(self) -> np.ndarray | None:
        """(K, obs_dim) where each abstract state of `transition_graph` sits in observation space, or None."""
        return None

    def embedding(self, obs: np.ndarray) -> np.ndarray | None:
        """Coordinates of observations in the model's latent space (the explorer's latent view), or None."""
        return None

    def fitted_state(self) -> dict[str, np.ndarray] | None:
        """The fit as named arrays that `from_fitted_state` turns back into this model, or None where the fit
        is more than arrays (Causal InfoGAN saves a checkpoint folder instead: `save`)."""
        return None

    @classmethod
    def from_fitted_state(cls: type[A], domain: PlanarDomain, arrays: dict[str, np.ndarray], **params) -> A:
        """The model `fitted_state` described, made with `params`."""
        raise CiganError(f"{cls.__name__} cannot be rebuilt from arrays")


def _same(a, b) -> bool:
    try:
        return bool(a == b)
    except (TypeError, ValueError):  # arrays and other values without a plain ==
        return a is b
