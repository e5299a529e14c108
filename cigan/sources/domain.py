"""Recorded trajectories as a domain without an oracle: `TrajectoryDomain`, what every method trains and plans on.

What happens to the episodes of a source (`cigan.sources.load_episodes`), in order:
1. Episodes with fewer than k_max + 1 observations cannot hold a training pair at the largest horizon; they are
   skipped and counted (`skipped`, printed by the CLI); no episode left is an error.
2. A fixed share of the episodes is held out for `cigan evaluate` (HELD_OUT_SHARE, at least one when there are
   two or more; chosen by a fixed seed, so `train`, `plan` and `evaluate` agree). Everything else trains.
3. `Scaling`: each dimension's [min, max] over the training episodes is mapped onto the networks' [-1, 1]
   (x_net = (x - shift) / scale; a constant dimension keeps scale 1). Every method works in these units; the CLI
   converts starts and goals from the data's own units and plans back (`to_net`, `to_data`). The transform is
   saved in each Causal InfoGAN checkpoint (config.json, meta "data"), and a checkpoint whose saved transform
   differs from the data's is refused (the data changed since training).
4. Episodes are rows of (N, T, D) walks; rows longer than MAX_ROW observations are cut into rows of at most
   MAX_ROW (pairs across a cut are lost: under k_max / MAX_ROW of them), shorter rows are padded by repeating
   their last observation (an agent standing still) and their true lengths kept; no training pair uses a padded
   step (`PlanarDomain.training_pairs(lengths=...)`), so pairs (o_t, o_{t+k}) never cross an episode boundary.

A domain's name encodes its source and selection (`data_name`), so a checkpoint names the data it was trained on
and `cigan.domains.make_domain` can rebuild the domain from it.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from functools import cached_property
from typing import ClassVar

import numpy as np

from cigan.domains.base import PlanarDomain
from cigan.domains.oracle import Verdict
from cigan.errors import CiganError
from cigan.sources import MINARI_PREFIX, Episodes, load_episodes, parse_dims

HELD_OUT_SHARE = 0.1
HELD_OUT_SEED = 20_181_203
"""Seed of the episode split (fixed: every command sees the same training episodes)."""
MAX_ROW = 1000
DEFAULT_K = (1, 1)
"""Pairs (o_t, o_{t+1}) unless --pair-k says otherwise: recorded data has no known step size."""
NOT_MEASURED = "feasibility not measured: recorded data has no oracle"


def data_name(source: str, field: str | None = None, dims: str | tuple[int, ...] | None = None,
              k_range: tuple[int, int] = DEFAULT_K) -> str:
    """The domain name of a source and selection: SOURCE, then ';field=F', ';dims=0,1', ';k=A,B' where given."""
    if ";" in source:
        raise CiganError(f"--data {source!r}: a source name with ';' is not supported (rename the file)")
    dims = parse_dims(dims) if isinstance(dims, str) else dims
    parts = [source]
    if field is not None:
        parts.append(f"field={field}")
    if dims is not None:
        parts.append("dims=" + ",".join(map(str, dims)))
    if tuple(k_range) != DEFAULT_K:
        parts.append(f"k={k_range[0]},{k_range[1]}")
    return ";".join(parts)


def is_data_name(name: str) -> bool:
    head = name.split(";")[0]
    return head.startswith(MINARI_PREFIX) or head.endswith(".npz")


def parse_pair_k(text: str) -> tuple[int, int]:
    """'K' or 'A,B' → (A, B): the pair horizon k ~ U{A..B}."""
    try:
        ks = [int(v) for v in text.split(",")]
    except ValueError:
        ks = []
    if len(ks) == 1:
        ks = ks * 2
    if len(ks) != 2 or not 1 <= ks[0] <= ks[1] <= 10_000:
        raise CiganError(f"--pair-k {text!r}: expected K or A,B with 1 ≤ A ≤ B ≤ 10000 (pairs (o_t, o_t+k))")
    return ks[0], ks[1]


@dataclass(frozen=True)
class Scaling:
    """x_net = (x - shift) / scale, per dimension (see the module doc, step 3)."""

    shift: np.ndarray
    scale: np.ndarray

    @classmethod
    def fit(cls, obs: np.ndarray) -> "Scaling":
        lo, hi = obs.min(axis=0), obs.max(axis=0)
        half = (hi - lo) / 2
        return cls((hi + lo) / 2, np.where(half > 0, half, 1.0))

    def to_net(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x, dtype=np.float64) - self.shift) / self.scale

    def to_data(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, dtype=np.float64) * self.scale + self.shift

    def to_dict(self) -> dict:
        return {"shift": self.shift.tolist(), "scale": self.scale.tolist()}

    def matches(self, saved: dict) -> bool:
        try:
            return bool(np.allclose(saved["shift"], self.shift, rtol=1e-9, atol=1e-12)
                        and np.allclose(saved["scale"], self.scale, rtol=1e-9, atol=1e-12))
        except (KeyError, TypeError, ValueError):
            return False


def as_walks(episodes: Episodes, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Episodes `ids` as padded rows (R, T, D) and their lengths (R,) (module doc, step 4), without a Python loop
    over observations."""
    starts, lengths = episodes.starts[ids], episodes.lengths[ids]
    n_rows = -(-lengths // MAX_ROW)  # ceil
    row_episode = np.repeat(np.arange(len(ids)), n_rows)
    row_part = np.arange(len(row_episode)) - np.repeat(np.cumsum(n_rows) - n_rows, n_rows)
    row_start = starts[row_episode] + row_part * MAX_ROW
    row_length = np.minimum(lengths[row_episode] - row_part * MAX_ROW, MAX_ROW)
    width = int(row_length.max())
    steps = np.minimum(np.arange(width)[None, :], row_length[:, None] - 1)
    return episodes.observations[row_start[:, None] + steps], row_length


def walk_horizon(walks: np.ndarray, lengths: np.ndarray, k: int) -> float:
    """The largest distance in the first two dimensions covered in k steps inside a row's first `lengths` steps
    (the oracle's horizon R of recorded or simulated episodes, as `PlanarDomain.horizon` of random walks)."""
    a, b = walks[:, :-k, :2], walks[:, k:, :2]
    valid = np.arange(a.shape[1])[None, :] + k < lengths[:, None]
    return float(np.linalg.norm(b - a, axis=-1)[valid].max()) if valid.any() else 0.0


@dataclass(eq=False)
class TrajectoryDomain(PlanarDomain):
    """Recorded episodes in the networks' units (see the module doc). No oracle: `check_plans` measures only the
    plans' lengths, `shortest_length` is unknown (NaN), and `reachable` is refused."""

    has_oracle: ClassVar[bool] = False
    source: str = ""
    field_name: str | None = None
    dims: tuple[int, ...] | None = None
    dim: int = 2
    scaling: Scaling | None = field(default=None, repr=False)
    walks: np.ndarray | None = field(default=None, repr=False)
    """(R, T, D) training rows in network units, padded (module doc, step 4)."""
    lengths: np.ndarray | None = field(default=None, repr=False)
    held_out_walks: np.ndarray | None = field(default=None, repr=False)
    held_out_lengths: np.ndarray | None = field(default=None, repr=False)
    n_episodes: int = 0
    n_held_out: int = 0
    skipped: int = 0
    """Episodes skipped as shorter than k_max + 1 observations."""

    @property
    def obs_dim(self) -> int:
        return self.dim

    @cached_property
    def digest(self) -> str:
        """SHA-256 of the training rows and their lengths (the explorer's fit cache keys on it)."""
        return hashlib.sha256(np.ascontiguousarray(self.walks).tobytes() + self.lengths.tobytes()).hexdigest()

    def summary(self) -> str:
        skipped = (f"; skipped {self.skipped} episode(s) shorter than {self.k_range[1] + 1} observations (the pair "
                   f"horizon k_max + 1)") if self.skipped else ""
        return (f"{self.source}: {self.n_episodes} episode(s) of {self.dim}-dimensional observations, "
                f"{self.n_episodes - self.n_held_out} training, {self.n_held_out} held out{skipped}")

    # ------------------------------------------------------------------ data
    def training_walks(self, seed: int) -> tuple[np.ndarray, np.ndarray | None]:
        """The recorded training rows and their lengths: the same for every seed (the seed draws the pairs)."""
        return self.walks, self.lengths

    def sample_trajectories(self, n: int | None = None, length: int | None = None, *, seed: int) -> np.ndarray:
        raise CiganError(f"domain {self.name!r} is recorded data: there is no simulator to sample new walks from")

    def held_out_pairs(self, seed: int = HELD_OUT_SEED) -> tuple[np.ndarray, np.ndarray]:
        """Pairs (o_t, o_{t+k}) of the held-out episodes, drawn as the training pairs are."""
        if self.n_held_out == 0:
            raise CiganError(f"{self.source}: only one episode, so none is held out to evaluate on; give at least "
                             "two episodes")
        o, o_next, _ = self.training_pairs(self.held_out_walks, seed=seed, lengths=self.held_out_lengths)
        return o, o_next

    def from_data(self, values: np.ndarray, what: str) -> np.ndarray:
        """A user's observation in the data's own units → network units (checked: size, finite)."""
        values = np.asarray(values, dtype=np.float64).reshape(-1)
        if len(values) != self.dim:
            raise CiganError(f"{what} has {len(values)} values, expected {self.dim} (the data's dimensions"
                             f"{'' if self.dims is None else ' ' + ','.join(map(str, self.dims))})")
        if not np.all(np.isfinite(values)):
            raise CiganError(f"{what} {values.tolist()} is not finite")
        return self.scaling.to_net(values)

    def to_data(self, values: np.ndarray) -> np.ndarray:
        return self.scaling.to_data(values)

    def checkpoint_meta(self) -> dict:
        return {"data": {"source": self.source, "field": self.field_name,
                         "dims": None if self.dims is None else list(self.dims), "k_range": list(self.k_range),
                         "scaling": self.scaling.to_dict(), "train_sha256": self.digest}}

    def check_checkpoint_meta(self, meta: dict, where: str) -> None:
        saved = meta.get("data") if isinstance(meta, dict) else None
        if not isinstance(saved, dict) or not self.scaling.matches(saved.get("scaling")):
            raise CiganError(f"checkpoint {where} was trained with another scaling of the data than "
                             f"{self.source!r} gives now (saved {saved.get('scaling') if isinstance(saved, dict) else None}"
                             f", now {self.scaling.to_dict()}): the data changed since training; retrain")

    # ------------------------------------------------------------------ no oracle
    def check_observation(self, obs: np.ndarray, what: str = "observation") -> np.ndarray:
        """An observation in network units (the explorer's clicks): the right size, finite, inside the data's
        bounding box [-1, 1]^D."""
        obs = np.asarray(obs, dtype=np.float64).reshape(-1)
        if len(obs) != self.dim:
            raise CiganError(f"{what} has {len(obs)} values, expected {self.dim} for {self.source!r}")
        if not np.all(np.isfinite(obs)):
            raise CiganError(f"{what} {obs.tolist()} is not finite")
        if np.any(np.abs(obs) > 1.0):
            raise CiganError(f"{what} is outside the data's bounding box")
        return obs

    def is_free(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64).reshape(-1, self.obs_dim)
        return np.all(np.abs(obs) <= 1.0, axis=1)

    @cached_property
    def horizon(self) -> float:
        """The largest distance (network units) covered in k_max steps inside a training episode."""
        return walk_horizon(self.walks, self.lengths, self.k_range[1])

    def shortest_length(self, starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
        return np.full(len(np.asarray(starts).reshape(-1, self.obs_dim)), np.nan)

    def reachable(self, starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
        raise CiganError(f"{self.source!r} is recorded data: whether a goal is reachable is not known (no oracle)")

    def check_plans(self, starts: np.ndarray, goals: np.ndarray, plans: list[np.ndarray | None],
                    *, reachable: np.ndarray | None = None) -> list[Verdict]:
        """No verdict: each plan's length in network units, `measured=False`."""
        out = []
        for plan in plans:
            if plan is None:
                out.append(Verdict(False, f"no plan ({NOT_MEASURED})", measured=False))
                continue
            plan = np.asarray(plan, dtype=np.float64)
            length = float(np.linalg.norm(np.diff(plan, axis=0), axis=1).sum())
            out.append(Verdict(False, NOT_MEASURED, length, measured=False))
        return out


def make_data_domain(name: str) -> TrajectoryDomain:
    """The domain of a data name (`data_name`): load, skip short episodes, split, scale, pad."""
    source, *options = name.split(";")
    opts = {}
    for opt in options:
        key, _, value = opt.partition("=")
        if key not in ("field", "dims", "k") or not value:
            raise CiganError(f"domain {name!r}: unknown option {opt!r}, expected field=F, dims=0,1 or k=A,B")
        opts[key] = value
    k_range = parse_pair_k(opts["k"]) if "k" in opts else DEFAULT_K
    dims = parse_dims(opts.get("dims"))
    episodes = load_episodes(source, opts.get("field"), dims)
    long_enough = np.flatnonzero(episodes.lengths > k_range[1])
    skipped = len(episodes.lengths) - len(long_enough)
    if len(long_enough) == 0:
        raise CiganError(f"{episodes.where}: all {skipped} episode(s) are shorter than {k_range[1] + 1} "
                         f"observations (the pair horizon k_max + 1 = {k_range[1] + 1}), so there is no training "
                         f"pair; the longest has {int(episodes.lengths.max())} (lower --pair-k)")
    rng = np.random.default_rng(HELD_OUT_SEED)
    n = len(long_enough)
    n_held = 0 if n < 2 else int(np.clip(round(HELD_OUT_SHARE * n), 1, n - 1))
    order = rng.permutation(long_enough)
    held, train = np.sort(order[:n_held]), np.sort(order[n_held:])
    walks, lengths = as_walks(episodes, train)
    valid = np.arange(walks.shape[1])[None, :] < lengths[:, None]
    scaling = Scaling.fit(walks[valid])
    held_walks, held_lengths = as_walks(episodes, held) if n_held else (None, None)
    return TrajectoryDomain(
        name=name, walls=[], step_std=0.0, k_range=k_range, n_trajectories=len(walks),
        trajectory_length=walks.shape[1], description=episodes.where, source=source,
        field_name=opts.get("field"), dims=dims, dim=episodes.dim, scaling=scaling, walks=scaling.to_net(walks),
        lengths=lengths, held_out_walks=None if held_walks is None else scaling.to_net(held_walks),
        held_out_lengths=held_lengths, n_episodes=n, n_held_out=n_held, skipped=skipped)
