"""Episodes from the local Minari store (`--data minari:DATASET_ID`), read with the optional `minari` package.

The store is `$MINARI_DATASETS_PATH` when set, else Minari's default (~/.minari/datasets); nothing is downloaded.
Each Minari episode holds T + 1 observations (the last one after the final action), all of which are used. Dict
observations (PointMaze: `observation` (x, y, vx, vy), `achieved_goal`, `desired_goal`) are read from the entry
`field`, default "observation"; an array observation space needs no field.
"""

from __future__ import annotations

import numpy as np

from cigan.errors import CiganError
from cigan.sources import Episodes, check_episodes, select_dims

DEFAULT_FIELD = "observation"
INSTALL = 'pip install -e ".[gym]"'


def _minari():
    try:
        import minari
    except ImportError:
        raise CiganError(f"--data minari:... needs the minari package, which is not installed: {INSTALL} (or "
                         "pip install 'minari[hdf5]')") from None
    return minari


def store_path() -> str:
    from minari.storage.datasets_root_dir import get_dataset_path

    return str(get_dataset_path())


def load_minari(dataset_id: str, field: str | None = None, dims: tuple[int, ...] | None = None) -> Episodes:
    """Every episode of the local dataset `dataset_id`; its observations' `field` (dict spaces) and `dims`."""
    minari = _minari()
    local = sorted(minari.list_local_datasets())
    if dataset_id not in local:
        listed = ", ".join(local[:20]) + (", ..." if len(local) > 20 else "") if local else "none"
        raise CiganError(f"Minari dataset {dataset_id!r} is not in the local store {store_path()!r} (it has: "
                         f"{listed}); set MINARI_DATASETS_PATH to the store that holds it, or download it with "
                         f"`minari download {dataset_id}`")
    try:
        dataset = minari.load_dataset(dataset_id)
        episodes = list(dataset.iterate_episodes())
    except (OSError, ValueError, KeyError) as e:
        raise CiganError(f"Minari dataset {dataset_id!r} cannot be read ({type(e).__name__}: {e})") from None
    where = f"Minari dataset {dataset_id!r}"
    if not episodes:
        raise CiganError(f"{where} has no episodes, expected at least one")
    chunks = []
    for ep in episodes:
        obs = ep.observations
        if isinstance(obs, dict):
            name = field or DEFAULT_FIELD
            if name not in obs:
                raise CiganError(f"{where} has dict observations with entries {', '.join(map(repr, sorted(obs)))}; "
                                 f"no {name!r}: choose one with --obs-field")
            obs = obs[name]
        elif field is not None:
            raise CiganError(f"{where} has array observations, so --obs-field {field!r} names nothing; leave it out")
        obs = np.asarray(obs)
        chunks.append(obs.reshape(len(obs), -1) if obs.ndim != 2 else obs)
    if len({c.shape[1] for c in chunks}) > 1:
        raise CiganError(f"{where} has episodes with different observation sizes "
                         f"({sorted({c.shape[1] for c in chunks})}), expected one")
    what = where + (f" entry {field or DEFAULT_FIELD!r}" if isinstance(episodes[0].observations, dict) else "")
    obs = np.concatenate(chunks)
    lengths = np.array([len(c) for c in chunks])
    return check_episodes(select_dims(obs, dims, what), lengths, what)
