"""Episodes from a `.npz` file (`--data PATH.npz`), read by NumPy's own loader with `allow_pickle=False`.

Keys (FIELD is "observations" unless `--obs-field` names another array):
  * dense: FIELD of shape (N, T, D) — N episodes of T observations of D numbers each;
  * ragged: FIELD of shape (M, D) — every episode's observations one after the other — plus exactly one of
    `episode_lengths` (N,) integers ≥ 1 that sum to M, or `episode_starts` (N,) integers, the first 0, strictly
    increasing, all < M (episode i runs to the next start, the last to M).
Any other arrays in the file are ignored. Write one with
`np.savez("walks.npz", observations=obs, episode_lengths=lengths)`.
"""

from __future__ import annotations

import os
import stat
import zipfile
from pathlib import Path

import numpy as np

from cigan.errors import CiganError
from cigan.sources import Episodes, check_episodes, select_dims

DEFAULT_FIELD = "observations"
LENGTHS, STARTS = "episode_lengths", "episode_starts"
MAX_FILE_BYTES = 4 << 30


def _open(path: Path):
    """np.load of a regular file no larger than MAX_FILE_BYTES (a FIFO or a device is refused unopened)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise CiganError(f"data file {str(path)!r} does not exist") from None
    except OSError as e:
        raise CiganError(f"data file {str(path)!r} cannot be read: {e.strerror or e}") from None
    if not stat.S_ISREG(st.st_mode):
        raise CiganError(f"data file {str(path)!r} is not a regular file, expected a .npz file")
    if st.st_size > MAX_FILE_BYTES:
        raise CiganError(f"data file {str(path)!r} is {st.st_size:,} bytes, expected at most {MAX_FILE_BYTES:,}")
    try:
        f = np.load(path, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        raise CiganError(f"data file {str(path)!r} is not a readable .npz file ({e})") from None
    if not isinstance(f, np.lib.npyio.NpzFile):  # a .npy file: np.load returned the array itself
        raise CiganError(f"data file {str(path)!r} holds a single array, expected a .npz archive of named arrays "
                         f"(np.savez(path, {DEFAULT_FIELD}=...))")
    return f


def _array(f, key: str, where: str) -> np.ndarray:
    try:
        return f[key]
    except ValueError as e:  # an object array: it would need pickle
        raise CiganError(f"{where} array {key!r} cannot be read without pickle ({e}), expected a numeric array") \
            from None
    except (OSError, zipfile.BadZipFile, EOFError) as e:
        raise CiganError(f"{where} array {key!r} is damaged ({e})") from None


def _integers(a: np.ndarray, name: str, where: str) -> np.ndarray:
    if a.ndim != 1 or a.dtype.kind not in "iu" or len(a) == 0:
        raise CiganError(f"{where} array {name!r} has shape {a.shape} and dtype {a.dtype}, expected a non-empty "
                         "1-D array of integers")
    return a.astype(np.int64)


def load_npz(path: str | Path, field: str | None = None, dims: tuple[int, ...] | None = None) -> Episodes:
    """The episodes stored in `path` (see the module doc), their dimensions `dims`."""
    path = Path(path)
    field = field or DEFAULT_FIELD
    where = f"data file {str(path)!r}"
    with _open(path) as f:
        keys = sorted(f.files)
        if field not in keys:
            raise CiganError(f"{where} has no array {field!r} (it has {', '.join(map(repr, keys)) or 'none'}); "
                             f"expected {field!r} of shape (N, T, D), or (M, D) with {LENGTHS!r} or {STARTS!r}")
        obs = _array(f, field, where)
        what = f"{where} array {field!r}"
        if obs.ndim == 3:
            if LENGTHS in keys or STARTS in keys:
                raise CiganError(f"{what} is dense, shape {obs.shape}, and the file also has "
                                 f"{LENGTHS if LENGTHS in keys else STARTS!r}; expected (M, D) observations with "
                                 "episode lengths, or (N, T, D) without them")
            n, t, d = obs.shape
            if n == 0 or t == 0:
                raise CiganError(f"{what} has shape {obs.shape}, expected at least one episode of one observation")
            obs, lengths = obs.reshape(n * t, d), np.full(n, t)
        elif obs.ndim == 2:
            if (LENGTHS in keys) == (STARTS in keys):
                raise CiganError(f"{what} has shape {obs.shape} (ragged episodes), so the file needs exactly one of "
                                 f"{LENGTHS!r} or {STARTS!r}; it has " +
                                 ("both" if LENGTHS in keys else "neither"))
            m = len(obs)
            if LENGTHS in keys:
                lengths = _integers(_array(f, LENGTHS, where), LENGTHS, where)
                if lengths.min() < 1:
                    raise CiganError(f"{where} array {LENGTHS!r} has episode {int(np.argmin(lengths))} of length "
                                     f"{int(lengths.min())}, expected lengths ≥ 1")
                if lengths.sum() != m:
                    raise CiganError(f"{where} array {LENGTHS!r} sums to {int(lengths.sum()):,}, expected {m:,} "
                                     f"(the rows of {field!r})")
            else:
                starts = _integers(_array(f, STARTS, where), STARTS, where)
                if starts[0] != 0 or np.any(np.diff(starts) <= 0) or starts[-1] >= m:
                    raise CiganError(f"{where} array {STARTS!r} is {_preview(starts)}, expected integers that begin "
                                     f"at 0, strictly increase and stay below {m:,} (the rows of {field!r})")
                lengths = np.diff(np.append(starts, m))
        else:
            raise CiganError(f"{what} has shape {obs.shape}, expected (N, T, D) episodes or (M, D) observations "
                             f"with {LENGTHS!r} or {STARTS!r}")
    obs = select_dims(obs, dims, what) if obs.dtype.kind in "fiub" else obs
    return check_episodes(obs, lengths, what)


def _preview(a: np.ndarray) -> str:
    return "[" + ", ".join(map(str, a[:6].tolist())) + (", ...]" if len(a) > 6 else "]")
