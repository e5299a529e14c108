"""The `cigan` command line: `cigan evaluate`, `cigan plan`, `cigan train`, `cigan explore`, `cigan data`.

Each subcommand is a dataclass whose field docstrings are its --help. User mistakes raise `CiganError` and are
printed as one line, `error: ...`, with exit status 2 — never a traceback.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import sys
import time
import typing
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path
from typing import Annotated, Union

import numpy as np
import tyro

from cigan.errors import CiganError, TrainingDiverged
from cigan.model.config import TrainConfig
from cigan.model.config_check import MAX_SEED, ConfigError

MAX_SEEDS = 1000
MAX_WORKERS = 1024  # local Ray workers; a cluster is sized by --ray
MAX_CLUSTERS = 4096
MAX_RESTARTS = 20
DEFAULT_DATA_CLUSTERS = 64
"""Clusters of the baselines on --data without --n-clusters (no dev feasibility to choose on)."""


def parse_point(text: str, what: str) -> np.ndarray:
    """'X,Y' or 'X,Y,KEY' → array; a clear error for anything else."""
    try:
        return np.array([float(v) for v in text.split(",")], dtype=np.float64)
    except ValueError:
        raise CiganError(f"{what} {text!r} is not a comma-separated list of numbers, expected X,Y or X,Y,KEY") from None


def check_range(flag: str, value: int | None, lo: int, hi: int, what: str = "") -> None:
    """`CiganError` unless lo <= value <= hi (None passes: the flag's default)."""
    if value is not None and value < lo:
        raise CiganError(f"{flag} must be at least {lo:,}{what}, got {value:,}")
    if value is not None and value > hi:
        raise CiganError(f"{flag} must be at most {hi:,}{what}, got {value:,}")


@dataclass
class DataFlags:
    """Your own trajectories instead of a built-in domain (README "Your own trajectories", `cigan.sources`)."""

    data: str | None = None
    """Recorded episodes instead of --domain: PATH.npz (an array "observations" (N, T, D), or (M, D) with
    "episode_lengths" or "episode_starts") or minari:DATASET_ID (the local Minari store, $MINARI_DATASETS_PATH)."""
    obs_field: str | None = None
    """--data only: the observations to learn from (.npz: the array's key, default "observations"; Minari dict
    observations: the entry, default "observation")."""
    dims: str | None = None
    """--data only: the observation dimensions to keep, e.g. 0,1 (PointMaze: the ball's x, y); default all."""
    pair_k: str = "1"
    """--data only: training pairs (o_t, o_t+k) with k ~ U{A..B}, given as K or A,B."""

    def domain_name(self, domain: str | None, required: bool = True) -> str | None:
        """--domain, or the domain name of --data (exactly one of them)."""
        from cigan.sources.domain import data_name, parse_pair_k

        if self.data is None:
            if self.obs_field is not None or self.dims is not None or self.pair_k != "1":
                raise CiganError("--obs-field, --dims and --pair-k apply to --data only")
            if domain is None and required:
                raise CiganError("give --domain (a built-in domain) or --data (your own trajectories)")
            return domain
        if domain is not None:
            raise CiganError(f"give --domain or --data, not both (got --domain {domain} and --data {self.data})")
        return data_name(self.data, self.obs_field, self.dims, parse_pair_k(self.pair_k))

    def make(self, domain: str | None):
        """The domain of --domain or --data; recorded data prints what was loaded (and what was skipped)."""
        from cigan.domains import make_domain

        made = make_domain(self.domain_name(domain))
        if not made.has_oracle:
            print(made.summary(), file=sys.stderr)
        return made


def to_network_units(domain, text: str, what: str) -> np.ndarray:
    """--start / --goal: in the data's own units for recorded data (converted), else the domain's checked point."""
    point = parse_point(text, f"--{what}")
    return domain.check_observation(point, what) if domain.has_oracle else domain.from_data(point, what)


DataSource = Annotated[DataFlags, tyro.conf.OmitArgPrefixes]


@dataclass
class Evaluate:
    """Score a method on a domain's fixed test pairs: hyper-parameters chosen on dev, every seed reported. On
    --data (no oracle): held-out transition likelihood, paths found and plan lengths for every candidate."""

    method: str
    """cigan (Causal InfoGAN, best of 3 restarts on dev), cigan-paper (the paper's recipe as written), infogan,
    kmeans, temporal-kmeans, spectral, replay-graph (Dijkstra over the training observations, no learning), or a
    reference: no-plan, straight, reachable-straight."""
    domain: str | None = None
    """tunnels, door-key, rescaled-door-key, or maze:PATH (or --data)."""
    source: DataSource = field(default_factory=DataFlags)
    seeds: int = 3
    """Number of training seeds (0 .. seeds-1); each seed has its own training data."""
    protocol: str = "data"
    """imagined (plans from the model alone: Causal InfoGAN's T and G, the baselines' centroids) or data (may read
    the training data: data graph, routes through real observations, the replay graph)."""
    out: Path | None = None
    """Write the results as JSON here (checked writable before the run; an existing file only with --overwrite)."""
    overwrite: bool = False
    """Replace an existing --out file."""
    save_plans: bool = False
    """Also write, per test pair, the start, goal, planned waypoints (or null) and the oracle's verdict."""
    workers: int | None = None
    """Spread the (seed × candidate) fits over this many local Ray workers (pip install -e ".[ray]"); the
    results are the same as serially."""
    ray: str | None = None
    """Run the fits on the Ray cluster at this address (HOST:PORT, from `ray start --head`)."""

    def run(self) -> None:
        from cigan.evaluation import evaluate, format_table, method_options
        from cigan.io import PendingFile, json_bytes

        check_range("--seeds", self.seeds, 1, MAX_SEEDS)
        check_range("--workers", self.workers, 1, MAX_WORKERS)
        domain = self.source.make(self.domain)
        method_options(self.method, self.protocol)
        if not domain.has_oracle and (self.method == "reachable-straight" or self.save_plans):
            raise CiganError(f"{'--save-plans' if self.save_plans else 'reachable-straight'} needs an oracle, which "
                             "recorded data (--data) has not")
        if not domain.has_oracle:
            domain.held_out_pairs()  # one episode only: nothing to evaluate on, said before any fit
        # the output is reserved (a temporary beside it) before the run, so a bad --out fails in a second
        pending = PendingFile(self.out, overwrite=self.overwrite) if self.out is not None else None
        try:
            if domain.has_oracle:
                result = evaluate(domain, self.method, self.seeds, protocol=self.protocol, save_plans=self.save_plans,
                                  workers=self.workers, ray_address=self.ray)
                print(format_table(result))
            else:
                from cigan.evaluation.held_out import evaluate_held_out, format_held_out

                result = evaluate_held_out(domain, self.method, self.seeds, protocol=self.protocol)
                print(format_held_out(result))
            if pending is not None:
                pending.commit(json_bytes(result))
                print(f"wrote {self.out}")
        finally:
            if pending is not None:
                pending.discard()


@dataclass
class Plan:
    """Plan from a start to a goal with one method and print the plan and the oracle's verdict (on --data: the
    plan in the data's own units; feasibility is not measured)."""

    method: str
    """cigan, kmeans, temporal-kmeans, spectral, replay-graph, or a reference (no-plan, straight,
    reachable-straight)."""
    start: str
    """X,Y (or X,Y,KEY on door-key domains; KEY is 0 or the key scale); on --data one value per dimension, in
    the data's own units."""
    goal: str
    """X,Y (or X,Y,KEY), or the data's dimensions."""
    domain: str | None = None
    """tunnels, door-key, rescaled-door-key, or maze:PATH (or --data)."""
    source: DataSource = field(default_factory=DataFlags)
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
        from cigan.evaluation import method_options, method_spec
        from cigan.evaluation.selection import BestOnDev, dev_feasibility

        check_range("--seed", self.seed, 0, MAX_SEED)
        check_range("--n-clusters", self.n_clusters, 1, MAX_CLUSTERS)
        domain = self.source.make(self.domain)
        spec = method_spec(self.method)
        options = method_options(self.method, self.protocol)
        start = to_network_units(domain, self.start, "start")
        goal = to_network_units(domain, self.goal, "goal")
        if not domain.has_oracle and self.method in ("reachable-straight",):
            raise CiganError("reachable-straight needs an oracle, which recorded data (--data) has not")
        data = Dataset.generate(domain, self.seed)
        if self.method == "cigan":
            from cigan.causal_infogan import CausalInfoGAN
            from cigan.domains import shipped_model

            shipped = shipped_model(domain.name)
            ckpt = self.checkpoint or (shipped if domain.has_oracle and (shipped / "config.json").exists() else None)
            model = CausalInfoGAN.load(ckpt, domain, **options) if ckpt else \
                CausalInfoGAN(domain, seed=self.seed, **options).fit(data)
            self._report(domain, model, start, goal, {"checkpoint": str(ckpt) if ckpt else None})
            return
        candidates = spec.grid
        if self.n_clusters is not None:
            if self.n_clusters < 1:
                raise CiganError(f"--n-clusters must be at least 1, got {self.n_clusters}")
            candidates = [{"n_clusters": self.n_clusters}] if "n_clusters" in spec.grid[0] else spec.grid
        if not domain.has_oracle and len(candidates) > 1:  # nothing to choose on without an oracle
            candidates = [{"n_clusters": self.n_clusters or DEFAULT_DATA_CLUSTERS}]
        chooser = BestOnDev(count=len(candidates))  # one candidate: kept without a dev score
        for p in candidates:
            m = spec.make(domain, seed=self.seed, **p, **options).fit(data)
            chooser.offer((m, p), partial(dev_feasibility, domain, m))
        model, params = chooser.best
        self._report(domain, model, start, goal, params)

    def _report(self, domain, model, start: np.ndarray, goal: np.ndarray, params: dict) -> None:
        plan = model.plan_observations(start[None], goal[None])[0]
        verdict = domain.check_plans(start[None], goal[None], [plan])[0]
        if not domain.has_oracle:  # back to the data's own units
            start, goal = domain.to_data(start), domain.to_data(goal)
            plan = None if plan is None else domain.to_data(plan)
            verdict.length = None if plan is None else float(np.linalg.norm(np.diff(plan, axis=0), axis=1).sum())
        out = {"plan": None if plan is None else plan.tolist(),
               "feasible": bool(verdict.feasible) if verdict.measured else None,
               "reason": verdict.reason, "length": None if plan is None else verdict.length, "params": params,
               "protocol": self.protocol}
        if self.json:
            print(json.dumps(out))
        else:
            print(f"{self.method} ({params or 'no hyper-parameters'}, {self.protocol} protocol) from {start.tolist()} "
                  f"to {goal.tolist()}:")
            print("  no plan" if plan is None else "  " + " → ".join(
                "(" + ", ".join(f"{v:.3f}" for v in w) + ")" for w in plan))
            print(f"  oracle: {verdict.reason}" if verdict.measured else f"  {verdict.reason}")


STATE_DIR = "train-state"
"""OUT/train-state/: run.json (how the run was started) and restartK.safetensors (the resumable training state of
each restart, `cigan.model.train_state`), from the start of `cigan train` until its checkpoint is saved."""


@dataclass
class Train:
    """Train Causal InfoGAN (or the InfoGAN / GAN variant) on a domain's data and save a checkpoint folder.

    The training state (weights, optimisers, random generators) is saved to OUT/train-state/ every
    --checkpoint-every iterations; `cigan train --resume OUT` continues a killed run exactly as if it had not
    stopped (same weights, bit for bit). A run whose losses or weights become NaN or inf stops with exit status 3
    and saves nothing more."""

    domain: str | None = None
    """tunnels, door-key, rescaled-door-key, or maze:PATH (this, or --data, unless --resume)."""
    source: DataSource = field(default_factory=DataFlags)
    out: Path | None = None
    """Checkpoint folder to write (model.safetensors + config.json, one atomic unit). A folder that is not empty
    and not a Causal InfoGAN checkpoint is refused unless --overwrite (required unless --resume)."""
    config: Annotated[TrainConfig, tyro.conf.OmitArgPrefixes] = field(default_factory=TrainConfig)
    log_dir: Path | None = None
    """TensorBoard log folder (default: OUT/tensorboard); each run logs to its own subfolder, run-TIME-seedN."""
    restarts: int = 1
    """Train up to this many models and keep the best on the domain's dev pairs (stops at 99% dev feasibility);
    `cigan evaluate --method cigan` uses 3."""
    checkpoint_every: int = 500
    """Save the resumable training state every this many iterations (and after the last one)."""
    resume: Path | None = None
    """Continue the killed run in this folder (a `cigan train --out` folder with a train-state/), with the
    domain, settings and TensorBoard folder it was started with; other flags must agree with them or be left out."""
    overwrite: bool = False
    """Write into a non-empty --out folder that is not a Causal InfoGAN checkpoint (its other files are kept)."""

    def run(self) -> None:
        from cigan.causal_infogan import CausalInfoGAN
        from cigan.data import Dataset
        from cigan.domains import make_domain
        from cigan.io import write_json

        check_range("--restarts", self.restarts, 1, MAX_RESTARTS)
        check_range("--checkpoint-every", self.checkpoint_every, 1, 10_000_000)
        if self.resume is not None:
            self._load_run()
        elif self.source.domain_name(self.domain, required=False) is None or self.out is None:
            raise CiganError("--domain (or --data) and --out are required (or --resume DIR to continue a run)")
        self.config.validate(flags=True)
        self.domain = self.source.domain_name(self.domain)
        self.source = DataFlags()  # from here on the domain name says everything (run.json stores it)
        domain = make_domain(self.domain)
        if not domain.has_oracle:
            print(domain.summary(), file=sys.stderr)
        out, state_dir = self.out, self.out / STATE_DIR
        if self.resume is None:
            self._check_out(out)
            try:
                state_dir.mkdir(parents=True, exist_ok=True)
            except OSError as e:
                raise CiganError(f"--out {str(out)!r}: cannot create {str(state_dir)!r} ({e.strerror or e})") from None
            for old in state_dir.glob("restart*.safetensors"):  # a new run: an older run's state is not resumed
                old.unlink()
            log_dir = _new_run_dir(self.log_dir or out / "tensorboard", self.config.seed)
            inside = log_dir.resolve().is_relative_to(out.resolve())  # stored relative to OUT: the folder can move
            write_json(state_dir / "run.json", {
                "format": "cigan-train-run", "version": 1, "domain": self.domain, "config": self.config.to_dict(),
                "restarts": self.restarts,
                "log_dir": str(log_dir.resolve().relative_to(out.resolve()) if inside else log_dir.resolve())})
        else:
            log_dir = out / self._run["log_dir"]  # an absolute path stays as it is
        options = {k: v for k, v in asdict(self.config).items() if k != "seed"}
        model = CausalInfoGAN(domain, seed=self.config.seed, log_dir=log_dir, restarts=self.restarts, **options)
        t0 = time.perf_counter()
        try:
            model.fit(Dataset.generate(domain, self.config.seed), state_dir=state_dir,
                      checkpoint_every=self.checkpoint_every)
        except TrainingDiverged as e:
            kept = ", ".join(sorted(p.name for p in state_dir.glob("restart*.safetensors"))) or "none yet"
            before = f"the checkpoint in {str(out)!r} is unchanged" if _has_checkpoint(out) else "no checkpoint saved"
            raise TrainingDiverged(f"{e}; nothing saved after the last good training state ({kept} in "
                                   f"{str(state_dir)!r}); {before}", e.iteration) from None
        seconds = time.perf_counter() - t0
        model.save(out)
        shutil.rmtree(state_dir, ignore_errors=True)  # the checkpoint is complete: nothing left to resume
        restarts = "" if not model.restart_dev_ else \
            f" ({len(model.restart_dev_)} restarts, dev {', '.join(f'{100 * f:.1f}%' for f in model.restart_dev_)})"
        print(f"trained {self.config.latent} Causal InfoGAN on {domain.name} in {seconds:.0f} s{restarts}; "
              f"saved {out}")

    def _check_out(self, out: Path) -> None:
        if out.exists() and not out.is_dir():
            raise CiganError(f"--out {str(out)!r} is a file, expected a checkpoint folder")
        if not out.parent.is_dir():
            raise CiganError(f"--out {str(out)!r}: folder {str(out.parent)!r} does not exist")
        if out.is_dir() and any(out.iterdir()) and not self.overwrite and not _has_checkpoint(out) \
                and not (out / STATE_DIR / "run.json").is_file():
            raise CiganError(f"--out {str(out)!r} is a non-empty folder that is not a Causal InfoGAN checkpoint; "
                             "refusing to write into it (add --overwrite, or choose an empty or new folder)")

    def _load_run(self) -> None:
        """Set domain, out, config, restarts and the TensorBoard folder from the --resume folder's run.json."""
        from cigan.io import read_text_capped

        folder = self.resume
        run_file = folder / STATE_DIR / "run.json"
        if not folder.is_dir():
            raise CiganError(f"--resume {str(folder)!r} " + ("is a file, expected a checkpoint folder"
                                                             if folder.exists() else "does not exist"))
        if not run_file.is_file():
            done = " (it holds a finished checkpoint)" if _has_checkpoint(folder) else ""
            raise CiganError(f"--resume {str(folder)!r} has no training state to resume{done}: expected "
                             f"{str(run_file)!r}, which `cigan train --out` writes while it trains")
        try:
            run = json.loads(read_text_capped(run_file, 1 << 20, "run file"))
            if not isinstance(run, dict):
                raise ValueError(f"not a JSON object but a {type(run).__name__}")
        except ValueError as e:
            raise CiganError(f"{str(run_file)!r} is not a valid run file ({e})") from None
        for key, kind in (("domain", str), ("config", dict), ("restarts", int), ("log_dir", str)):
            if not isinstance(run.get(key), kind) or isinstance(run.get(key), bool):
                raise CiganError(f"{str(run_file)!r}: field {key!r} must be a {kind.__name__}, got {run.get(key)!r}")
        try:
            saved = TrainConfig.from_dict(run["config"])
        except (CiganError, TypeError) as e:
            raise CiganError(f"{str(run_file)!r}: bad training config ({e})") from None
        given = {f.name: getattr(self.config, f.name) for f in dataclasses.fields(TrainConfig)}
        default = asdict(TrainConfig())
        for name, value in given.items():  # a flag left at its default takes the saved value
            if value != default[name] and value != getattr(saved, name):
                raise CiganError(f"--{name.replace('_', '-')} {value} differs from the run being resumed "
                                 f"({getattr(saved, name)}); --resume continues the run as it was started")
        for flag, value, saved_value in (("--domain", self.domain, run["domain"]), ("--out", self.out, folder),
                                         ("--restarts", self.restarts if self.restarts != 1 else None,
                                          run["restarts"])):
            if value is not None and value != saved_value:
                raise CiganError(f"{flag} {value} differs from the run being resumed ({saved_value})")
        self.domain, self.out, self.config, self.restarts = run["domain"], folder, saved, run["restarts"]
        self._run = {"log_dir": Path(run["log_dir"])}


def _has_checkpoint(folder: Path) -> bool:
    from cigan.model.checkpoint import is_checkpoint

    return folder.is_dir() and is_checkpoint(folder)


def _new_run_dir(base: Path, seed: int) -> Path:
    """base/run-YYYYmmdd-HHMMSS-seedN (a suffix if taken): every run's TensorBoard events in a folder of its own."""
    name = f"run-{time.strftime('%Y%m%d-%H%M%S')}-seed{seed}"
    path, k = base / name, 2
    while path.exists():
        path, k = base / f"{name}-{k}", k + 1
    return path


@dataclass
class Explore:
    """Open the 3D explorer in the browser: cluster maps, latent view, transition graph, click to plan."""

    domain: str | None = None
    """tunnels (the default), door-key, rescaled-door-key, maze:PATH, rope (the shipped rope model) or
    rope:CHECKPOINT (a rope image model's folder); or --data."""
    source: DataSource = field(default_factory=DataFlags)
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
        check_range("--n-clusters", self.n_clusters, 1, MAX_CLUSTERS)
        domain = self.source.domain_name(self.domain, required=False) or "tunnels"
        # The explorer is the only part that imports viser; the library never does.
        from explorer.app import main as explore

        if domain == "rope" or domain.startswith("rope:"):
            explore(domain, host=self.host, port=self.port, rope_data=self.rope_data)
            return
        explore(domain, host=self.host, port=self.port, runs=self.runs, left=self.left, right=self.right,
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

        check_range("--runs", self.runs, 1, 100_000)
        check_range("--pokes-per-run", self.pokes_per_run, 1, 10_000)
        check_range("--seed", self.seed, 0, MAX_SEED)
        check_range("--n-nodes", self.n_nodes, 3, 1000)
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


SUBCOMMANDS = {"evaluate": (Evaluate,), "plan": (Plan,), "train": (Train, TrainConfig), "explore": (Explore,),
               "rope": (DataRope,)}


def _flag_kinds(classes: tuple[type, ...]) -> dict[str, tuple]:
    """--flag → (int, float or the tuple of a Literal's choices, optional) for the numeric and Literal fields of a
    subcommand's dataclasses (nested ones flattened)."""
    kinds = {}
    for cls in classes:
        for name, hint in typing.get_type_hints(cls).items():
            args = set(typing.get_args(hint)) - {type(None)} or {hint}
            if args in ({int}, {float}):
                kinds["--" + name.replace("_", "-")] = (args.pop(), type(None) in typing.get_args(hint))
            elif typing.get_origin(hint) is typing.Literal:
                kinds["--" + name.replace("_", "-")] = (typing.get_args(hint), False)
    return kinds


def check_numeric_flags(argv: list[str]) -> None:
    """A numeric flag's value that does not parse (`--seeds three`, `--iterations 1e20`), or a value outside a
    Literal flag's choices (`--latent binry`), as one `CiganError` line, before tyro would print its multi-line box.
    Ranges are checked by each command."""
    command = next((a for a in argv if a in SUBCOMMANDS), None)
    if command is None:
        return
    kinds = _flag_kinds(SUBCOMMANDS[command])
    for i, arg in enumerate(argv):
        flag, eq, value = arg.partition("=")
        if flag not in kinds:
            continue
        if not eq:
            if i + 1 >= len(argv):
                continue  # tyro says the value is missing
            value = argv[i + 1]
        kind, optional = kinds[flag]
        if value == "None" and optional:
            continue  # an optional flag's null (tyro's spelling)
        if isinstance(kind, tuple):
            if value not in kind:
                raise CiganError(f"{flag} must be one of {', '.join(kind)}, got {value!r}")
            continue
        try:
            kind(value)
        except ValueError:
            expected = "an integer" if kind is int else "a number"
            raise CiganError(f"{flag} expects {expected}, got {value!r}") from None


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        check_numeric_flags(argv)
    except CiganError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        cmd = tyro.cli(Command, args=argv, prog="cigan", description="Causal InfoGAN: plannable representations.")
    except ConfigError as e:  # a TrainConfig checks itself when tyro makes it from the flags
        print(f"error: {e.flag_message}", file=sys.stderr)
        return 2
    try:
        cmd.run()
    except CiganError as e:
        print(f"error: {e}", file=sys.stderr)
        return getattr(e, "exit_code", 2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
