"""Trajectory data of your own, behind one interface: `--data SOURCE` of `cigan train / evaluate / plan / explore`.

SOURCE is one of
  * `PATH.npz`: NumPy arrays (`cigan.sources.npz` documents the keys), read with `allow_pickle=False`;
  * `minari:DATASET_ID`: a dataset in the local Minari store (`$MINARI_DATASETS_PATH`, else ~/.minari/datasets),
    read with the optional `minari` package (`pip install -e ".[gym]"`; `cigan.sources.minari_store`).

Selection: `field` names the observations to learn from (the .npz key, default "observations"; for a Minari
dataset with dict observations the entry, default "observation", as PointMaze's (x, y, vx, vy)); `dims` keeps
some of their dimensions (e.g. (0, 1): PointMaze's ball position), default all.

Whatever the source, the result is `Episodes`: every episode's observations concatenated, (M, D) float64, and
the episode lengths (N,), checked here (finite values, lengths that add up). Training pairs are drawn inside
episodes (`cigan.sources.domain`), never across their boundaries.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cigan.errors import CiganError

MINARI_PREFIX = "minari:"
MAX_DIM = 64
"""Most observation dimensions the MLP networks take (`cigan.model.checkpoint`'s bound)."""


@dataclass(frozen=True)
class Episodes:
    """Observations of N episodes, concatenated: episode i is `observations[starts[i] : starts[i] + lengths[i]]`."""

    observations: np.ndarray
    """(M, D) float64, finite."""
    lengths: np.ndarray
    """(N,) int64, each ≥ 1, summing to M."""
    where: str
    """The source in words, for messages ("'walks.npz' array 'observations'")."""

    @property
    def starts(self) -> np.ndarray:
        return np.concatenate([[0], np.cumsum(self.lengths)[:-1]]).astype(np.int64)

    @property
    def dim(self) -> int:
        return self.observations.shape[1]


def parse_dims(text: str | None) -> tuple[int, ...] | None:
    """'0,1' → (0, 1); None → None (all dimensions)."""
    if text is None:
        return None
    try:
        dims = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise CiganError(f"--dims {text!r} is not a comma-separated list of integers, expected e.g. 0,1") from None
    if len(set(dims)) != len(dims):
        raise CiganError(f"--dims {text!r} names a dimension twice, expected distinct dimensions")
    return dims


def select_dims(obs: np.ndarray, dims: tuple[int, ...] | None, where: str) -> np.ndarray:
    """The columns `dims` of (M, D) observations; a clear error for a dimension that does not exist."""
    if dims is None:
        return obs
    bad = [d for d in dims if not 0 <= d < obs.shape[1]]
    if bad:
        raise CiganError(f"--dims {','.join(map(str, dims))}: {where} has {obs.shape[1]} dimension(s) "
                         f"(0..{obs.shape[1] - 1}), got dimension {bad[0]}")
    return obs[:, list(dims)]


def check_episodes(obs: np.ndarray, lengths: np.ndarray, where: str) -> Episodes:
    """`Episodes` of concatenated observations (M, D) and lengths (N,), or a `CiganError` naming the problem."""
    if obs.dtype.kind not in "fiub":
        raise CiganError(f"{where} has dtype {obs.dtype}, expected numbers (float or int)")
    if obs.ndim != 2 or obs.shape[0] == 0 or obs.shape[1] == 0:
        raise CiganError(f"{where} has shape {obs.shape}, expected (observations, dimensions) with both ≥ 1")
    if obs.shape[1] > MAX_DIM:
        raise CiganError(f"{where} has {obs.shape[1]} dimensions, expected at most {MAX_DIM} (choose some with "
                         "--dims)")
    obs = obs.astype(np.float64)
    finite = np.isfinite(obs)
    if not finite.all():
        row, col = np.argwhere(~finite)[0]
        episode = int(np.searchsorted(np.cumsum(lengths), row, side="right"))
        start = int(np.sum(lengths[:episode]))
        raise CiganError(f"{where} has {int((~finite).sum())} non-finite value(s) (NaN or inf), expected finite "
                         f"numbers; the first is episode {episode}, step {row - start}, dimension {col} "
                         f"({obs[row, col]})")
    return Episodes(obs, lengths.astype(np.int64), where)


def load_episodes(source: str, field: str | None = None, dims: tuple[int, ...] | None = None) -> Episodes:
    """The episodes of `source` (PATH.npz or minari:DATASET_ID), their observations' `field` and `dims`."""
    if source.startswith(MINARI_PREFIX):
        from cigan.sources.minari_store import load_minari

        return load_minari(source[len(MINARI_PREFIX):], field, dims)
    if source.endswith(".npz"):
        from cigan.sources.npz import load_npz

        return load_npz(source, field, dims)
    raise CiganError(f"--data {source!r} is not a data source, expected PATH.npz or minari:DATASET_ID")


__all__ = ["Episodes", "MINARI_PREFIX", "check_episodes", "load_episodes", "parse_dims", "select_dims"]
