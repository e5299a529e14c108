"""The model's own encodings of the frames the rope view shows, computed once and kept beside the checkpoint.

A goal click in the rope view encodes its start and goal frames with the model's own encoder before it can plan
(`RopeWorld.plan`): for the shipped model the hybrid encoder, the amortised guess refined by a short latent search
(4 restarts × 50 steps through G), 0.4–1.3 s a frame on one core — most of a click's time
(`python benchmarks/rope_latency.py`). A click can only pick a frame of the view's sample, so the sample's encodings are computed once (`python -m explorer.rope_encodings CHECKPOINT`, ≈ 8 minutes on one core for the
shipped model's 589 frames) and saved as CHECKPOINT/encodings.npz; any frame not in the file is encoded at its
first click and remembered for the next. Every frame is encoded alone, in the file as at a click, so both give it
the same encoding (`explorer.rope_state.own_encoding`).

The file records a digest of everything the encodings depend on — the checkpoint's files, the frames' bytes and
the encoder's settings — and is used only where that digest matches (`key`).
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np

from cigan.errors import CiganError
from cigan.io import hash_checkpoint, write_atomic

FILE = "encodings.npz"
ENCODER_FIELDS = ("encoder", "restarts", "steps", "hybrid_restarts", "hybrid_steps", "lr", "seed")
"""`RopeAbstraction` attributes the model's own encoding depends on."""


def key(checkpoint: Path, model, frames: np.ndarray) -> str:
    """Digest of the checkpoint's files, the frames and the encoder's settings."""
    h = hash_checkpoint(checkpoint)
    h.update(np.ascontiguousarray(frames, np.float32).tobytes())
    h.update(json.dumps({f: getattr(model, f, None) for f in ENCODER_FIELDS}, sort_keys=True, default=str).encode())
    return h.hexdigest()


def load(checkpoint: Path, model, frames: np.ndarray, index: np.ndarray) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """{data index: (s, z)} from CHECKPOINT/encodings.npz where its digest matches `frames` (the frames at
    `index`), else {} (no file, another model or data, a broken file)."""
    path = Path(checkpoint) / FILE
    if not path.is_file():
        return {}
    try:
        with np.load(path, allow_pickle=False) as f:
            if str(f["key"]) != key(checkpoint, model, frames):
                return {}
            idx, s, z = f["index"], f["s"], f["z"]
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
        return {}
    wanted = set(int(i) for i in index)
    return {int(i): (s[r], z[r]) for r, i in enumerate(idx) if int(i) in wanted}


def save(checkpoint: Path, model, frames: np.ndarray, index: np.ndarray, s: np.ndarray, z: np.ndarray) -> Path:
    """Write CHECKPOINT/encodings.npz for the frames at `index` (atomically)."""
    buf = io.BytesIO()
    np.savez_compressed(buf, key=np.array(key(checkpoint, model, frames)), index=np.asarray(index, np.int64),
                        s=np.asarray(s, np.float32), z=np.asarray(z, np.float32))
    path = Path(checkpoint) / FILE
    write_atomic(path, buf.getvalue())
    return path


def main(checkpoint: Path | None = None, data: Path | None = None, threads: int = 1) -> None:
    """Encode every frame the rope view shows (its sample of `data`, else the checkpoint's own data) with the model's
    own encoder, one frame at a time as a click does (`explorer.rope_state.own_encoding`), and save them beside the
    checkpoint (default: the shipped one)."""
    import time

    import torch
    from tqdm import tqdm

    from explorer.registry import ASSETS
    from explorer.rope_state import own_encoding
    from explorer.rope_view import load_world

    torch.set_num_threads(threads)
    checkpoint = Path(checkpoint or ASSETS / "models" / "rope-cigan" / "checkpoint")
    if not (checkpoint / "config.json").is_file():
        raise CiganError(f"--checkpoint {str(checkpoint)!r} is not a rope checkpoint folder (no config.json)")
    world = load_world(checkpoint, data, calibrate=False)
    frames = world.data.frames[world.index]
    t0 = time.perf_counter()
    rows = [own_encoding(world.model, f) for f in tqdm(frames, desc="encoding", unit="frame")]
    path = save(checkpoint, world.model, frames, world.index, np.stack([r[0] for r in rows]),
                np.stack([r[1] for r in rows]))
    print(f"{len(frames)} frames encoded ({world.model.encoder}) in {time.perf_counter() - t0:.0f} s: {path}")
    world.close()


if __name__ == "__main__":
    import sys

    import tyro

    try:
        tyro.cli(main)
    except CiganError as e:
        sys.exit(f"error: {e}")
