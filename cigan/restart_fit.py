"""Causal InfoGAN's fit (`cigan.causal_infogan.CausalInfoGAN.fit`, `fit_together`): up to `restarts` models
trained, each offered with its dev feasibility to `cigan.evaluation.selection.Restarts`, the best one kept; one
model at a time, or several (one per seed) as one batched ensemble a round."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from cigan.data import Dataset
from cigan.errors import CiganError
from cigan.model.train import train
from cigan.planning.tables import PlanningTables

if TYPE_CHECKING:
    from cigan.causal_infogan import CausalInfoGAN
    from cigan.model.config import TrainConfig
    from cigan.model.model import CausalInfoGANModel

__all__ = ["RestartFit", "fit", "fit_together"]


class RestartFit:
    """The restarts of one CausalInfoGAN's fit, each planned with as it is offered (its dev score needs plans)."""

    def __init__(self, abstraction: CausalInfoGAN) -> None:
        from cigan.evaluation.selection import Restarts  # cigan.evaluation loads the baselines

        abstraction.check_params()
        self.abstraction = abstraction
        self.restarts = Restarts(abstraction.train_config, abstraction.restarts, abstraction.restart_target)

    def config(self, k: int) -> TrainConfig:
        """The training config of restart k (`Restarts.config`)."""
        return self.restarts.config(k)

    def offer(self, model: CausalInfoGANModel, data: Dataset) -> bool:
        """Attach a trained restart and offer it with its dev score (taken only with several restarts); True when
        no further restart is needed."""
        a = self.abstraction
        a.attach(model, PlanningTables.of(model, data))
        return self.restarts.offer((model, a.planning_tables_), a.dev_feasibility)

    def keep_best(self) -> CausalInfoGAN:
        """The abstraction with the best restart attached; `restart_dev_`: each restart's dev feasibility, in
        training order (empty with one restart)."""
        a = self.abstraction
        a.restart_dev_ = self.restarts.scores
        model, tables = self.restarts.best
        return a if model is a.model_ else a.attach(model, tables)


def fit(abstraction: CausalInfoGAN, data: Dataset, *, callback=None, state_dir: str | Path | None = None,
        checkpoint_every: int = 500) -> CausalInfoGAN:
    """`CausalInfoGAN.fit`: each restart trained by `cigan.model.train.train` in turn (its log folder
    `restartK` below `log_dir` with several restarts, its resumable state `state_dir/restartK.safetensors`) until
    one reaches the target."""
    a = abstraction
    restarts = RestartFit(a)
    for k in range(a.restarts):
        log_dir = a.log_dir if a.log_dir is None or a.restarts == 1 else Path(a.log_dir) / f"restart{k}"
        state = None if state_dir is None else Path(state_dir) / f"restart{k}.safetensors"
        model = train(a.domain, data, restarts.config(k), log_dir=log_dir, progress=a.progress,
                      callback=callback, state_path=state, checkpoint_every=checkpoint_every)
        if restarts.offer(model, data):
            break
    return restarts.keep_best()


def fit_together(abstractions: list[CausalInfoGAN], datas: list[Dataset]) -> list[CausalInfoGAN]:
    """`CausalInfoGAN.fit_together`: each round of restarts trains every model still short of its target as one
    batched ensemble (`cigan.model.ensemble`), which gives each model bit for bit what `fit` gives it."""
    from cigan.model.ensemble import train_ensemble  # only the batched path needs it

    if any(a.domain.name != abstractions[0].domain.name for a in abstractions):
        raise CiganError("fit_together: every model must be of the same domain")
    fits = [RestartFit(a) for a in abstractions]
    todo = list(range(len(abstractions)))
    for k in range(max(a.restarts for a in abstractions)):
        todo = [i for i in todo if k < abstractions[i].restarts]
        if not todo:
            break
        models = train_ensemble(abstractions[0].domain, [datas[i] for i in todo],
                                [fits[i].config(k) for i in todo])
        todo = [i for i, m in zip(todo, models) if not fits[i].offer(m, datas[i])]
    return [f.keep_best() for f in fits]
