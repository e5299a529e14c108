"""Causal InfoGAN as an `Abstraction` (paper §3–§4): train, encode with Q, plan over abstract states, decode.

Protocols (`protocol`, `cigan.protocols`): "imagined" plans with the trained networks only; "data" may also read
the training data (the data graph, the routes and edges decoders). A protocol sets the default graph and decoder;
any option given explicitly overrides it, and the imagined protocol refuses options that read data
(`cigan.planning.options`, which also builds the graph and decoder the options name).

Planning graph (discrete latents):
  * graph="hallucinated" (the imagined protocol's default): no abstract graph search — a graph over observations
    G hallucinates, hops accepted by the reachability critic (`cigan.planning.imagined.HallucinatedGraph`); every
    waypoint is generated. Works for the continuous latent and for InfoGAN too (nodes from the prior's codes).
  * graph="model" (the paper, §4.3): T's transition matrix, edges where T(s'|s) > ε.
  * graph="data": P(s'|s) from counts of Q's hard labels on the real training pairs (pairs that stay in one state
    not counted unless `count_self`), edges where P > ε (`PlanningTables.pair_counts`).
Decoders (`cigan.planning.decoders`, one class each): "routes" (real crossings and routes through each state's
real observations), "edges" (the means of each edge's real pairs), "generator" (each edge a generated pair, best
of `n_samples` z by D) and "sequential" (the paper's chain of G1 then G2, best of K by D). Continuous latents: the
plan is a linear interpolation between the Q means of start and goal (`n_interp` steps), decoded by the
generator. Plans always begin at the real start and end at the real goal. The model is `CausalInfoGANModel`
(`cigan.model.model`); the training data enters planning only through `PlanningTables` (`cigan.planning.tables`).
The class composes these parts: its parameters are `cigan.causal_infogan_params.CausalInfoGANParams`'s, its fit
trains and chooses the restarts (`cigan.restart_fit`), checkpoints are written and read by `cigan.planning.saved`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from cigan import restart_fit
from cigan.causal_infogan_params import CausalInfoGANParams
from cigan.data import Dataset
from cigan.domains import PlanarDomain
from cigan.errors import CiganError
from cigan.model.config import TrainConfig
from cigan.model.model import CausalInfoGANModel
from cigan.names import DATA_DECODERS, DATA_GRAPHS, DECODERS, GRAPHS, PROTOCOLS
from cigan.planning import TransitionGraph, saved
from cigan.planning.decoders import ImaginedPlans, PathDecoder
from cigan.planning.imagined import HallucinatedGraph, ImaginedConfig
from cigan.planning.options import (abstract_graph, abstract_plans, changed_protocol, graph_decoder, protocol_options,
                                    routes_decoder)
from cigan.planning.tables import PlanningTables

__all__ = ["CausalInfoGAN", "straddling_share", "protocol_options", "GRAPHS", "DECODERS", "PROTOCOLS"]
# the names are cigan.names' own objects, re-exported for readers of this module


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


class CausalInfoGAN(CausalInfoGANParams):
    """Causal InfoGAN: Q's hard labels are the abstract states; Dijkstra plans over them; see the module doc. The
    constructor's parameters, their defaults and checks: `CausalInfoGANParams`."""

    FAMILY = "generative"

    # ------------------------------------------------------------------ the trained model
    @property
    def can_imagine(self) -> bool:
        """The trained model has the reachability critic the imagined protocol's hallucinated graph needs."""
        return self._check_fitted().critic is not None

    def _replan(self, params: dict) -> "CausalInfoGAN":
        new = type(self)(self.domain, **params)
        new.restart_dev_ = self.restart_dev_
        new.attach(self.model_, self.planning_tables_)
        if hasattr(self, "saved_graph_"):  # the same networks: a graph saved with them still fits
            new.saved_graph_ = self.saved_graph_
        return new

    def is_fitted(self) -> bool:
        return hasattr(self, "model_")

    @property
    def tables_(self) -> dict[str, np.ndarray]:
        """The planning tables' arrays by field name (`PlanningTables.by_field`; {} without tables)."""
        return {} if self.planning_tables_ is None else self.planning_tables_.by_field()

    # ------------------------------------------------------------------ capabilities
    def transition_graph(self) -> TransitionGraph | None:
        """The Q-label data graph or T's graph; None for the hallucinated graph and the continuous latent."""
        return self.graph_

    def state_centres(self) -> np.ndarray | None:
        """The mean of the training observations of each state (the planning tables'), or None without tables."""
        return None if self.planning_tables_ is None else self.planning_tables_.routes.state_means

    def embedding(self, obs: np.ndarray) -> np.ndarray:
        """Q's posterior parameters of the observations (`CausalInfoGANModel.posterior_params`)."""
        return np.asarray(self._check_fitted().posterior_params(np.asarray(obs, dtype=np.float64)), dtype=np.float64)

    # ------------------------------------------------------------------ fitting
    def fit(self, data: Dataset, *, callback=None, state_dir: str | Path | None = None,
            checkpoint_every: int = 500) -> "CausalInfoGAN":
        """Train on `data`; `callback(model, iteration, losses)` is passed to `train` (called every
        `log_every` iterations, the model in eval mode; returning False stops training early). With
        `restarts` > 1, the best of the restarts on the dev pairs (see `CausalInfoGANParams`). `state_dir`: a folder for
        each restart's resumable training state (`restartK.safetensors`, see `train`); a fit with the same folder
        continues where one was killed. `cigan.restart_fit` trains the restarts."""
        return restart_fit.fit(self, data, callback=callback, state_dir=state_dir, checkpoint_every=checkpoint_every)

    @classmethod
    def fit_together(cls, abstractions: list["CausalInfoGAN"], datas: list[Dataset]) -> list["CausalInfoGAN"]:
        """Fit several (one per seed, say) at once: each round of restarts trains every model still short of its
        target as one batched ensemble (`cigan.model.ensemble`), which gives each model bit for bit what `fit`
        gives it. They must share the domain and differ in their seed only."""
        return restart_fit.fit_together(abstractions, datas)

    def dev_feasibility(self) -> float:
        """Feasibility of this model's plans on the domain's fixed dev pairs (cigan.evaluation.pairs)."""
        from cigan.evaluation.selection import dev_feasibility

        return dev_feasibility(self.domain, self)

    @classmethod
    def from_model(cls, domain: PlanarDomain, model: CausalInfoGANModel, data: Dataset, **options) -> "CausalInfoGAN":
        """Wrap an already trained model; `data` gives the planning tables (labels of the training pairs)."""
        self = cls(domain, seed=model.config.seed, **options, **_config_kwargs(model.config))
        self.check_params()  # before the tables are built (a second on the full data)
        return self.attach(model, PlanningTables.of(model, data))

    def attach(self, model: CausalInfoGANModel, tables: PlanningTables | None) -> "CausalInfoGAN":
        """Plan with this trained model and its planning tables (None: none, as for the continuous latent): the
        parts the options name are built now, the hallucinated graph on first use."""
        self.check_params()
        self.model_ = model
        if not hasattr(self, "restart_dev_"):
            self.restart_dev_: list[float] = []
        self.planning_tables_ = tables
        self.routes_ = routes_decoder(model, tables, self.route_radius, n_samples=self.n_samples,
                                      sequential=self.planning_decoder == "sequential", seed=self.seed + 3)
        self.hallucinated_ = None  # built on first use (HallucinatedGraph: a few seconds)
        self.graph_ = abstract_graph(self.planning_graph, model, tables, self.epsilon, self.count_self)
        return self

    def _check_fitted(self) -> CausalInfoGANModel:
        if not hasattr(self, "model_"):
            raise CiganError("this CausalInfoGAN is not trained yet: call fit(data) or CausalInfoGAN.load(...)")
        return self.model_

    # ------------------------------------------------------------------ save / load
    def save(self, directory: str | Path) -> Path:
        """Checkpoint the model, its planning tables, the hallucinated graph if built (a load then skips its
        build) and `planning_options` (`cigan.planning.saved`)."""
        return saved.write(directory, self.domain, self._check_fitted(), self.planning_tables_, self.hallucinated_,
                           self.planning_options, self.restart_dev_)

    @classmethod
    def load(cls, directory: str | Path, domain: PlanarDomain, *, latent: str | None = None, **options
             ) -> "CausalInfoGAN":
        """Load a checkpoint saved by `save`; planning options default to the saved ones, `options` override (a
        new protocol brings its own graph and decoder unless they are given too)."""
        stored = saved.read(directory, domain, latent=latent)
        planning = {"protocol": "data", **stored.planning}
        planning.update(changed_protocol(planning["protocol"], options))
        self = cls(domain, seed=stored.model.config.seed, progress=False, **planning,
                   **_config_kwargs(stored.model.config))
        self.check_params()
        if stored.model.latent.discrete and stored.tables is None and (self.planning_graph in DATA_GRAPHS
                                                                       or self.planning_decoder in DATA_DECODERS):
            raise CiganError(f"checkpoint {str(directory)!r} has no planning tables (saved without CausalInfoGAN?)")
        self.restart_dev_ = stored.restart_dev
        self.attach(stored.model, stored.tables)
        self.saved_graph_ = stored.graph  # a saved HallucinatedGraph (`hallucinated` uses it if its config fits)
        return self

    # ------------------------------------------------------------------ encode / plan / decode
    def encode(self, obs: np.ndarray) -> np.ndarray:
        """Hard Q labels: state indices (n,) for discrete latents, Q means (n, dim) for the continuous one."""
        model = self._check_fitted()
        obs = np.asarray(obs, dtype=np.float64).reshape(-1, model.obs_dim)
        if model.latent.discrete:
            return model.encode_index(obs)
        return model.encode_codes(obs).double().numpy()

    def plan(self, s_start: np.ndarray, s_goal: np.ndarray) -> list[Sequence | None]:
        """Abstract plans. With graph="hallucinated" there is no abstract search: each plan is just [start, goal]
        and `decode` finds the route among G's samples (its waypoints are the plan)."""
        model = self._check_fitted()
        return abstract_plans(self.planning_graph, model, self.graph_, s_start, s_goal, n_interp=self.n_interp)

    def decode(self, paths, starts, goals) -> list[np.ndarray | None]:
        """Waypoints of the abstract plans from each start to its goal, by `path_decoder`."""
        return self.path_decoder().decode(paths, starts, goals)

    def prepare_start(self, start: np.ndarray) -> None:
        """The imagined protocol: link `start` to the hallucinated graph now (`HallucinatedGraph.prepare_starts`)."""
        if self.planning_graph == "hallucinated":
            model = self._check_fitted()
            self.hallucinated().prepare_starts(np.asarray(start, dtype=np.float64).reshape(-1, model.obs_dim))

    def path_decoder(self) -> PathDecoder:
        """The decoder of this model's plans (`cigan.planning.decoders`): the imagined planner for the hallucinated
        graph, else the one `planning_decoder` names (`cigan.planning.options.graph_decoder`)."""
        model = self._check_fitted()
        if self.planning_graph == "hallucinated":
            return ImaginedPlans(self.hallucinated())
        return graph_decoder(self.planning_decoder, model, self.routes_, n_samples=self.n_samples, seed=self.seed + 2)

    def hallucinated(self, **options) -> HallucinatedGraph:
        """The graph of the imagined protocol for this model (built once, then cached): from the checkpoint's
        saved graph when it was built under the same config; `options`: other ImaginedConfig fields."""
        if self.hallucinated_ is None:
            self.hallucinated_ = HallucinatedGraph(self._check_fitted(), ImaginedConfig(**{"seed": self.seed,
                                                                                          **options}),
                                                   saved=getattr(self, "saved_graph_", None))
        return self.hallucinated_

    # ------------------------------------------------------------------ diagnostics
    def straddling(self, obs: np.ndarray, regions: np.ndarray) -> float:
        """`straddling_share` of the Q labels of `obs` against their region ids (discrete latents)."""
        return straddling_share(self.encode(obs), regions)


def _config_kwargs(config: TrainConfig) -> dict:
    d = config.to_dict()
    d.pop("seed")
    return d
