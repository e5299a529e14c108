"""Small file helpers: atomic writes, so that a failed or interrupted write never leaves a broken file, and
bounded reads of user files (regular files only, with a size cap), so that a FIFO or /dev/zero cannot hang or
exhaust memory."""

from __future__ import annotations

import hashlib
import json
import os
import stat
import tempfile
from pathlib import Path

import numpy as np

from cigan.errors import CiganError


def write_atomic(path: str | Path, data: bytes) -> None:
    """Write to a temporary file beside `path` (`.NAME.XXXX.tmp`), fsync it, then rename it into place (atomic on
    POSIX). A kill leaves either the old file or the new one, plus at worst a stale temporary (`stale_temporaries`).
    An OS error (read-only folder, `path` a folder, disk full) is a `CiganError`."""
    path = Path(path)
    if path.parent and not path.parent.exists():
        raise CiganError(f"cannot write {str(path)!r}: folder {str(path.parent)!r} does not exist")
    if path.is_dir():
        raise CiganError(f"cannot write {str(path)!r}: it is a folder")
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as e:
        raise CiganError(f"cannot write {str(path)!r}: {e.strerror or e}") from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the file the usual permissions
        os.replace(tmp, path)
    except BaseException as e:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(e, OSError):
            raise CiganError(f"cannot write {str(path)!r}: {e.strerror or e}") from None
        raise
    fsync_dir(path.parent)


def stale_temporaries(folder: str | Path, name: str) -> list[Path]:
    """The temporaries `write_atomic(folder / name)` leaves when killed mid-write."""
    return sorted(Path(folder).glob(f".{name}.*.tmp"))


def fsync_dir(path: str | Path) -> None:
    """Make a rename inside folder `path` durable (best effort: not every platform can open a folder)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def read_capped(path: str | Path, limit: int, what: str = "file") -> bytes:
    """The bytes of the regular file `path`, at most `limit` of them; `CiganError` for anything else.

    Opened non-blocking and checked with fstat before reading, so a FIFO, a device (/dev/zero) or a folder is
    refused without blocking, and a file over `limit` bytes is refused without being read whole."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise CiganError(f"{what} {str(path)!r} does not exist") from None
    except IsADirectoryError:
        raise CiganError(f"{what} {str(path)!r} is a folder, expected a regular file") from None
    except OSError as e:
        raise CiganError(f"{what} {str(path)!r} cannot be opened: {e.strerror or e}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = ("a folder" if stat.S_ISDIR(st.st_mode) else "a FIFO" if stat.S_ISFIFO(st.st_mode) else
                    "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) else
                    "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
            raise CiganError(f"{what} {str(path)!r} is {kind}, expected a regular file")
        if st.st_size > limit:
            raise CiganError(f"{what} {str(path)!r} is {st.st_size:,} bytes, expected at most {limit:,}")
        chunks, total = [], 0
        while True:  # the size can change while reading: read at most limit + 1 bytes in any case
            chunk = os.read(fd, min(1 << 20, limit + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            if total > limit:
                raise CiganError(f"{what} {str(path)!r} is over {limit:,} bytes, expected at most {limit:,}")
        return b"".join(chunks)
    except OSError as e:
        raise CiganError(f"{what} {str(path)!r} cannot be read: {e.strerror or e}") from None
    finally:
        os.close(fd)


def read_text_capped(path: str | Path, limit: int, what: str = "file") -> str:
    """`read_capped` decoded as UTF-8; a byte-order mark at the start is dropped (`utf-8-sig`)."""
    data = read_capped(path, limit, what)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise CiganError(f"{what} {str(path)!r} is not UTF-8 text (byte {e.start}: {e.reason})") from None


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


CHECKPOINT_FILES = ("config.json", "model.safetensors")
"""The files of a saved model (`cigan.model.checkpoint`, `RopeAbstraction.save`) that what is derived from it
depends on."""


def hash_checkpoint(folder: str | Path, h=None):
    """`h` (a new SHA-256 when None) updated with the bytes of a checkpoint folder's CHECKPOINT_FILES, returned
    (OSError where one is missing): names what was derived from exactly this model (the explorer's saved views and
    encodings). Checkpoints from before `weights_sha256` have no hash in their config, so the files are hashed."""
    h = hashlib.sha256() if h is None else h
    for name in CHECKPOINT_FILES:
        h.update((Path(folder) / name).read_bytes())
    return h


class PendingFile:
    """An output file reserved before a long run: a temporary beside `path` is created at once (so a missing,
    read-only or full folder fails before the run, not after it), `commit` writes and renames it into place, and
    `discard` (or leaving the `with` block without a commit) removes it. `path` itself is untouched until then."""

    def __init__(self, path: str | Path, *, overwrite: bool = False, flag: str = "--out") -> None:
        self.path = path = Path(path)
        if path.is_dir():
            raise CiganError(f"{flag} {str(path)!r} is a folder, expected a file name")
        if path.exists() and not overwrite:
            raise CiganError(f"{flag} {str(path)!r} exists; refusing to overwrite it (add --overwrite)")
        if not path.parent.is_dir():
            raise CiganError(f"{flag} {str(path)!r}: folder {str(path.parent)!r} does not exist")
        try:
            fd, self.tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        except OSError as e:
            raise CiganError(f"{flag} {str(path)!r}: cannot write in folder {str(path.parent)!r} "
                             f"({e.strerror or e})") from None
        os.close(fd)

    def commit(self, data: bytes) -> None:
        try:
            with open(self.tmp, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(self.tmp, 0o666 & ~umask)
            os.replace(self.tmp, self.path)
        except OSError as e:
            self.discard()
            raise CiganError(f"cannot write {str(self.path)!r}: {e.strerror or e}") from None
        fsync_dir(self.path.parent)

    def discard(self) -> None:
        Path(self.tmp).unlink(missing_ok=True)

    def __enter__(self) -> "PendingFile":
        return self

    def __exit__(self, *exc) -> None:
        self.discard()


def json_bytes(obj: object) -> bytes:
    return (json.dumps(obj, indent=1, allow_nan=False) + "\n").encode()


def write_json(path: str | Path, obj: object) -> None:
    write_atomic(path, json_bytes(obj))


def write_npz(path: str | Path, **arrays) -> None:
    """`np.savez_compressed` of `arrays` to `path`, atomically (`write_atomic`)."""
    import io

    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    write_atomic(path, buf.getvalue())


def jsonable(x):
    """`x` with numpy arrays and scalars turned into lists and Python numbers, non-finite floats into None
    (JSON has no NaN), and dict keys into strings — for `write_json` of benchmark summaries."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        x = x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x
