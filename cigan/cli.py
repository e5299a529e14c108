"""The `cigan` command line: `cigan evaluate`, `cigan plan`, `cigan train`, `cigan explore`, `cigan data`.

Each subcommand is a dataclass whose field docstrings are its --help. User mistakes raise `CiganError` and are
printed as one line, `error: ...`, with exit status 2 — never a traceback.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Annotated, Union

import numpy as np
import tyro

from cigan.errors import CiganError
from cigan.model.config import TrainConfig


def parse_point(text: str, what: str) -> np.ndarray:
    """'X,Y' or 'X,Y,KEY' → array; a clear error for anything else."""
    try:
        return np.array([float(v) for v in text.split(",")], dtype=np.float64)
    except ValueError:
        raise CiganError(f"{what} {text!r} is not a comma-separated list of numbers, expected X,Y or X,Y,KEY") from None


@dataclass
class Evaluate:
    """Score a method on a domain's fixed test pairs: hyper-parameters chosen on dev, every seed reported."""

    domain: str
    """tunnels, door-key, rescaled-door-key, or maze:PATH."""
    method: str
    """cigan (Causal InfoGAN, best of 3 restarts on dev), cigan-paper (the paper's recipe as written), infogan,
    kmeans, temporal-kmeans, spectral, replay-graph (Dijkstra over the training observations, no learning), or a
    reference: no-plan, straight, reachable-straight."""
    seeds: int = 3
    """Number of training seeds (0 .. seeds-1); each seed has its own training data."""
    protocol: str = "data"
    """imagined (plans from the model alone: Causal InfoGAN's T and G, the baselines' centroids) or data (may read
    the training data: data graph, routes through real observations, the replay graph)."""
    out: Path | None = None
    """Write the results as JSON here."""
    save_plans: bool = False
    """Also write, per test pair, the start, goal, planned waypoints (or null) and the oracle's verdict."""

    def run(self) -> None:
        from cigan.domains import make_domain
        from cigan.evaluation import evaluate, format_table, method_options

        domain = make_domain(self.domain)
        method_options(self.method, self.protocol)
        if self.seeds < 1:
            raise CiganError(f"--seeds must be at least 1, got {self.seeds}")
        if self.out is not None and not self.out.parent.is_dir():
            raise CiganError(f"--out {str(self.out)!r}: folder {str(self.out.parent)!r} does not exist")
        result = evaluate(domain, self.method, self.seeds, protocol=self.protocol, save_plans=self.save_plans)
        print(format_table(result))
        if self.out is not None:
            from cigan.io import write_json

            write_json(self.out, result)
            print(f"wrote {self.out}")


@dataclass
class Plan:
    """Plan from a start to a goal with one method and print the plan and the oracle's verdict."""

    domain: str
    """tunnels, door-key, rescaled-door-key, or maze:PATH."""
    method: str
    """cigan, kmeans, temporal-kmeans, spectral, replay-graph, or a reference (no-plan, straight,
    reachable-straight)."""
    start: str
    """X,Y (or X,Y,KEY on door-key domains; KEY is 0 or the key scale)."""
    goal: str
    """X,Y (or X,Y,KEY)."""
    seed: int = 0
    """Training seed (data and model)."""
    n_clusters: int | None = None
    """Clusters for the clustering baselines; by default the value chosen on dev for this seed."""
    checkpoint: Path | None = None
    """Causal InfoGAN checkpoint folder (default: assets/models/DOMAIN-cigan if shipped, else train one)."""
    protocol: str = "data"
    """imagined or data (see `cigan evaluate --help`)."""
    json: bool = False
    """Print JSON: {"plan": [[x, y(, key)], ...] | null, "feasible": bool, "reason": str, "protocol": str}."""

    def run(self) -> None:
        from cigan.data import Dataset
        from cigan.domains import make_domain
        from cigan.evaluation import evaluation_set, method_options, method_spec
        from cigan.evaluation.metrics import score

        domain = make_domain(self.domain)
        spec = method_spec(self.method)
        options = method_options(self.method, self.protocol)
        start = domain.check_observation(parse_point(self.start, "--start"), "start")
        goal = domain.check_observation(parse_point(self.goal, "--goal"), "goal")
        data = Dataset.generate(domain, self.seed)
        if self.method == "cigan":
            from cigan.causal_infogan import CausalInfoGAN
            from cigan.domains import ASSETS

            shipped = ASSETS / "models" / f"{domain.name.replace('maze:', '')}-cigan"
            ckpt = self.checkpoint or (shipped if (shipped / "config.json").exists() else None)
            model = CausalInfoGAN.load(ckpt, domain, **options) if ckpt else \
                CausalInfoGAN(domain, seed=self.seed, **options).fit(data)
            self._report(domain, model, start, goal, {"checkpoint": str(ckpt) if ckpt else None})
            return
        candidates = spec.grid
        if self.n_clusters is not None:
            if self.n_clusters < 1:
                raise CiganError(f"--n-clusters must be at least 1, got {self.n_clusters}")
            candidates = [{"n_clusters": self.n_clusters}] if "n_clusters" in spec.grid[0] else spec.grid
        models = [spec.make(domain, seed=self.seed, **p, **options).fit(data) for p in candidates]
        if len(models) > 1:
            dev = evaluation_set(domain, "dev")
            scores = [score(domain, dev, m.plan_observations(dev.starts, dev.goals))[0]["feasibility"] for m in models]
            model, params = models[int(np.argmax(scores))], candidates[int(np.argmax(scores))]
        else:
            model, params = models[0], candidates[0]
        self._report(domain, model, start, goal, params)

    def _report(self, domain, model, start: np.ndarray, goal: np.ndarray, params: dict) -> None:
        plan = model.plan_observations(start[None], goal[None])[0]
        verdict = domain.check_plans(start[None], goal[None], [plan])[0]
        out = {"plan": None if plan is None else plan.tolist(), "feasible": bool(verdict.feasible),
               "reason": verdict.reason, "length": None if plan is None else verdict.length, "params": params,
               "protocol": self.protocol}
        if self.json:
            print(json.dumps(out))
        else:
            print(f"{self.method} ({params or 'no hyper-parameters'}, {self.protocol} protocol) from {start.tolist()} "
                  f"to {goal.tolist()}:")
            print("  no plan" if plan is None else "  " + " → ".join(
                "(" + ", ".join(f"{v:.3f}" for v in w) + ")" for w in plan))
            print(f"  oracle: {verdict.reason}")


@dataclass
class Train:
    """Train Causal InfoGAN (or the InfoGAN / GAN variant) on a domain's data and save a checkpoint folder."""

    domain: str
    """tunnels, door-key, rescaled-door-key, or maze:PATH."""
    out: Path
    """Checkpoint folder to write (model.safetensors + config.json, written atomically)."""
    config: Annotated[TrainConfig, tyro.conf.OmitArgPrefixes] = field(default_factory=TrainConfig)
    log_dir: Path | None = None
    """TensorBoard log folder (default: OUT/tensorboard)."""
    restarts: int = 1
    """Train up to this many models and keep the best on the domain's dev pairs (stops at 99% dev feasibility);
    `cigan evaluate --method cigan` uses 3."""

    def run(self) -> None:
        from cigan.causal_infogan import CausalInfoGAN
        from cigan.data import Dataset
        from cigan.domains import make_domain

        domain = make_domain(self.domain)
        self.config.validate()
        if not self.out.parent.is_dir():
            raise CiganError(f"--out {str(self.out)!r}: folder {str(self.out.parent)!r} does not exist")
        options = {k: v for k, v in asdict(self.config).items() if k != "seed"}
        model = CausalInfoGAN(domain, seed=self.config.seed, log_dir=self.log_dir or self.out / "tensorboard",
                              restarts=self.restarts, **options)
        t0 = time.perf_counter()
        model.fit(Dataset.generate(domain, self.config.seed))
        seconds = time.perf_counter() - t0
        model.save(self.out)
        restarts = "" if not model.restart_dev_ else \
            f" ({len(model.restart_dev_)} restarts, dev {', '.join(f'{100 * f:.1f}%' for f in model.restart_dev_)})"
        print(f"trained {self.config.latent} Causal InfoGAN on {domain.name} in {seconds:.0f} s{restarts}; "
              f"saved {self.out}")


@dataclass
class Explore:
    """Open the 3D explorer in the browser: cluster maps, latent view, transition graph, click to plan."""

    domain: str = "tunnels"
    """tunnels, door-key, rescaled-door-key, maze:PATH, rope (the shipped rope model) or rope:CHECKPOINT (a rope
    image model's folder)."""
    host: str = "127.0.0.1"
    """Interface to bind; 127.0.0.1 keeps it local, 0.0.0.0 exposes it to the network."""
    port: int = 8080
    """Port to serve on, 0 to 65535 (the next free one is taken if busy; 0: any free port)."""
    runs: Path | None = None
    """A folder of your own Causal InfoGAN checkpoints (folders with config.json + model.safetensors)."""
    left: str | None = None
    """Method on the left map (default: Causal InfoGAN if a checkpoint exists, else kmeans)."""
    right: str | None = None
    """Method on the right map (default: kmeans, or temporal-kmeans beside kmeans)."""
    n_clusters: int | None = None
    """Clusters of the baselines (default: the value chosen on dev in benchmarks/results, else 64)."""
    rope_data: Path | None = None
    """rope:CHECKPOINT only: a rope data folder to show (default: the training run's data, else 40 generated runs)."""

    def run(self) -> None:
        if not 0 <= self.port <= 65535:  # viser would die in its server thread and hang
            raise CiganError(f"--port must be from 0 to 65535 (0: any free port), got {self.port}")
        # The explorer is the only part that imports viser; the library never does.
        from explorer.app import main as explore

        if self.domain == "rope" or self.domain.startswith("rope:"):
            explore(self.domain, host=self.host, port=self.port, rope_data=self.rope_data)
            return
        explore(self.domain, host=self.host, port=self.port, runs=self.runs, left=self.left, right=self.right,
                n_clusters=self.n_clusters)


@dataclass
class DataRope:
    """Generate simulated rope runs (random pokes, camera frames, background subtraction) and save them to a folder.

    The folder's layout (rope.json, processed.npz, runNNN/img_XXXX.png + actions.npy + nodes.npy) is documented in
    cigan/rope/dataset.py; it is written to a temporary folder beside OUT and renamed into place, so a failed or
    interrupted run leaves nothing half-written."""

    runs: int
    """Number of runs; each starts from a random smooth rope shape."""
    out: Path
    """Folder to write (must not exist, or be empty)."""
    pokes_per_run: int = 30
    """Pokes per run (each run has pokes_per_run + 1 frames); 20% of pokes miss."""
    seed: int = 0
    """Seed of the simulator, the table textures and the camera noise: the same seed gives the same data."""
    n_nodes: int = 24
    """Nodes of the simulated rope (links = n_nodes - 1)."""
    progress: bool = True
    """Show progress bars."""

    def run(self) -> None:
        import time

        from cigan.rope import dataset

        if self.runs < 1:
            raise CiganError(f"--runs must be at least 1, got {self.runs}")
        if self.pokes_per_run < 1:
            raise CiganError(f"--pokes-per-run must be at least 1, got {self.pokes_per_run}")
        out = self.out
        if out.exists() and (not out.is_dir() or any(out.iterdir())):
            raise CiganError(f"--out {str(out)!r} exists and is not an empty folder; refusing to overwrite it")
        if not out.parent.is_dir():
            raise CiganError(f"--out {str(out)!r}: folder {str(out.parent)!r} does not exist")
        t0 = time.perf_counter()
        data = dataset.generate(self.runs, pokes_per_run=self.pokes_per_run, seed=self.seed, n_nodes=self.n_nodes,
                                progress=self.progress)
        dataset.save(data, out, progress=self.progress)
        print(f"wrote {len(data)} frames of {self.runs} runs ({self.pokes_per_run} pokes each, seed {self.seed}) to "
              f"{out} in {time.perf_counter() - t0:.1f} s")


@dataclass
class Data:
    """Generate a data set and save it to a folder: `cigan data rope --runs N --out DIR`."""

    dataset: tyro.conf.OmitSubcommandPrefixes[Union[
        Annotated[DataRope, tyro.conf.subcommand("rope")],
        Annotated[None, tyro.conf.Suppress],  # a one-member Union would collapse into a plain nested argument
    ]]

    def run(self) -> None:
        self.dataset.run()


Command = Union[
    Annotated[Evaluate, tyro.conf.subcommand("evaluate")],
    Annotated[Plan, tyro.conf.subcommand("plan")],
    Annotated[Train, tyro.conf.subcommand("train")],
    Annotated[Explore, tyro.conf.subcommand("explore")],
    Annotated[Data, tyro.conf.subcommand("data")],
]


def main(argv: list[str] | None = None) -> int:
    cmd = tyro.cli(Command, args=argv, prog="cigan", description="Causal InfoGAN: plannable representations.")
    try:
        cmd.run()
    except CiganError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
