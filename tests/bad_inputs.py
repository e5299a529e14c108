"""The bad-input matrix: every case of issue 11's "Why" (and the ones that held before it) as data, run through
`cigan.cli.main` (or a library call) by tests/test_reliability.py, and rendered as docs/bad-input-matrix.md.

Each case builds its inputs in a fresh folder (TMP in the table), runs one command and expects exit code `code`
with exactly one `error: ` line containing every one of `words` (for code 0: the words in stdout), no traceback,
and the folder byte-for-byte unchanged unless the case says what it may write (`check`).

Regenerate the table after changing a case or a message (the test fails while it is stale):

    .venv/bin/python tests/bad_inputs.py
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import io
import json
import os
import shutil
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "bad-input-matrix.md"
PLAN_TUNNELS = ("plan", "--domain", "tunnels", "--method", "straight", "--start", "0.5,0.5", "--goal", "0.6,0.6")
PLAN_CKPT = ("plan", "--domain", "tunnels", "--method", "cigan", "--checkpoint", "{tmp}/ckpt", "--start", "0.5,0.5",
             "--goal", "0.5,-0.5")
PLAN_MAZE = ("plan", "--domain", "maze:{tmp}/maze.txt", "--method", "straight", "--start", "-0.75,0.25", "--goal",
             "0.75,0.25")
TRAIN = ("train", "--domain", "tunnels", "--out", "{tmp}/out")
PLAN_DATA = ("plan", "--data", "{tmp}/walks.npz", "--method", "straight", "--start", "0,0", "--goal", "1,1")
TINY = ("--hidden", "16", "--batch", "32", "--log-every", "50")


@dataclass(frozen=True)
class Case:
    id: str
    area: str
    what: str
    """The bad input, in words."""
    argv: tuple[str, ...] = ()
    """The `cigan` arguments; "{tmp}" is the case's folder."""
    words: tuple[str, ...] = ()
    code: int = 2
    setup: Callable[[Path], None] | None = None
    call: Callable[[Path], None] | None = None
    """A library call instead of the CLI (its CiganError is the error line)."""
    check: Callable[[Path], None] | None = None
    """Replaces the "folder unchanged" check: asserts what the command may and may not have written."""
    held: bool = False
    """Already a clean error before issue 11."""
    skip: Callable[[], str | None] | None = None
    """Returns a reason to skip the case on this machine (None: run it)."""


# ============================================================================ set-ups
@functools.cache
def _checkpoint() -> Path:
    """A tiny trained tunnels checkpoint (20 iterations, hidden 16), made once per process."""
    from cigan.causal_infogan import CausalInfoGAN
    from cigan.data import Dataset
    from cigan.domains import make_domain

    domain = make_domain("tunnels")
    folder = Path(tempfile.mkdtemp(prefix="cigan-matrix-ckpt-"))
    CausalInfoGAN(domain, seed=0, iterations=20, hidden=16, batch=32, log_every=10, critic_iterations=0,
                  progress=False).fit(Dataset.generate(domain, 0)).save(folder / "ckpt")
    return folder / "ckpt"


def copy_checkpoint(tmp: Path, name: str = "ckpt") -> Path:
    shutil.copytree(_checkpoint(), tmp / name)
    return tmp / name


def edit_config(edit: Callable[[dict], None]) -> Callable[[Path], None]:
    def setup(tmp: Path) -> None:
        path = copy_checkpoint(tmp) / "config.json"
        info = json.loads(path.read_text())
        edit(info)
        path.write_text(json.dumps(info))
    return setup


def edit_weights(edit: Callable[[dict], None], *, rehash: bool = True) -> Callable[[Path], None]:
    """Rewrite model.safetensors with `edit(tensors)`; `rehash`: config.json names the new file (a consistent but
    bad pair), else it keeps naming the old one (weights from another save)."""
    def setup(tmp: Path) -> None:
        from safetensors.torch import load, save

        ckpt = copy_checkpoint(tmp)
        tensors = load((ckpt / "model.safetensors").read_bytes())
        edit(tensors)
        data = save(tensors)
        (ckpt / "model.safetensors").write_bytes(data)
        if rehash:
            info = json.loads((ckpt / "config.json").read_text())
            info["weights_sha256"] = hashlib.sha256(data).hexdigest()
            (ckpt / "config.json").write_text(json.dumps(info))
    return setup


def killed_after_commit(tmp: Path) -> None:
    """The state a save killed between its commit point and its last rename leaves: config.json names the new
    weights, which are still `model.safetensors.next`, beside the old `model.safetensors`."""
    from safetensors.torch import load, save

    ckpt = copy_checkpoint(tmp)
    tensors = load((ckpt / "model.safetensors").read_bytes())
    tensors["generator.g1.0.bias"] = tensors["generator.g1.0.bias"] + 0.01
    data = save(tensors)
    (ckpt / "model.safetensors.next").write_bytes(data)
    info = json.loads((ckpt / "config.json").read_text())
    info["weights_sha256"] = hashlib.sha256(data).hexdigest()
    (ckpt / "config.json").write_text(json.dumps(info))


def write(name: str, text: str | bytes) -> Callable[[Path], None]:
    def setup(tmp: Path) -> None:
        path = tmp / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return setup


def fifo(name: str) -> Callable[[Path], None]:
    def setup(tmp: Path) -> None:
        os.mkfifo(tmp / name)
    return setup


def fifo_config(tmp: Path) -> None:
    ckpt = copy_checkpoint(tmp)
    (ckpt / "config.json").unlink()
    os.mkfifo(ckpt / "config.json")


def grid_text(rows: int, cols: int, fill: str = "0") -> str:
    return "\n".join(fill * cols for _ in range(rows)) + "\n"


def one_free_cell(tmp: Path) -> None:
    lines = ["1" * 1000 for _ in range(1000)]
    lines[0] = "0" + "1" * 999
    (tmp / "maze.txt").write_text("\n".join(lines) + "\n")


def random_walls(tmp: Path) -> None:
    import numpy as np

    walls = np.random.default_rng(0).random((300, 300)) < 0.3
    (tmp / "maze.txt").write_text("\n".join("".join("1" if w else "0" for w in row) for row in walls) + "\n")


def rope_folder(tmp: Path) -> None:
    (tmp / "out" / "run000").mkdir(parents=True)
    (tmp / "out" / "rope.json").write_text(json.dumps({"format": "cigan-rope", "version": 1}))
    (tmp / "out" / "run000" / "img_0000.png").write_bytes(b"\x89PNG")


def rope_json_list(tmp: Path) -> None:
    (tmp / "rope" / "run00").mkdir(parents=True)
    (tmp / "rope" / "run00" / "img_0000.png").write_bytes(b"\x89PNG")
    (tmp / "rope" / "rope.json").write_text("[1, 2]")


def load_rope(tmp: Path) -> None:
    from cigan.rope import dataset

    dataset.load(tmp / "rope")


def run_file(config: dict | list) -> Callable[[Path], None]:
    def setup(tmp: Path) -> None:
        (tmp / "run" / "train-state").mkdir(parents=True)
        (tmp / "run" / "train-state" / "run.json").write_text(json.dumps(config))
    return setup


def default_run() -> dict:
    from cigan.model.config import TrainConfig

    return {"format": "cigan-train-run", "version": 1, "domain": "tunnels", "config": TrainConfig().to_dict(),
            "restarts": 1, "log_dir": "tensorboard/run-x"}


def nan_weights(tensors: dict) -> None:
    tensors["generator.g1.0.weight"][0, 0] = float("nan")


def wrong_extra_shape(tensors: dict) -> None:
    import torch

    tensors["extra.pair_counts"] = torch.zeros(3, 3)


def other_save(tensors: dict) -> None:
    tensors["generator.g1.0.bias"] = tensors["generator.g1.0.bias"] + 1.0


def not_writable_sys() -> str | None:
    """A folder nobody can write in, even root: /sys on Linux."""
    try:
        fd, name = tempfile.mkstemp(dir="/sys")
    except OSError:
        return None
    os.close(fd)
    os.unlink(name)
    return "/sys is writable here"


def no_fifo() -> str | None:
    return None if hasattr(os, "mkfifo") else "no FIFOs on this platform"


# ============================================================================ post-conditions
def diverged_nothing_saved(tmp: Path) -> None:
    out = tmp / "out"
    assert not (out / "model.safetensors").exists() and not (out / "config.json").exists()
    assert not list((out / "train-state").glob("restart*.safetensors"))  # no state of a NaN model


def loads_the_next_weights(tmp: Path) -> None:
    from safetensors.torch import load

    from cigan.model import checkpoint

    loaded = checkpoint.load(tmp / "ckpt").model.state_dict()["generator.g1.0.bias"]
    assert (loaded == load((tmp / "ckpt" / "model.safetensors.next").read_bytes())["generator.g1.0.bias"]).all()
    assert (tmp / "ckpt" / "model.safetensors.next").exists()  # load reads the folder, it does not change it


def diverged_checkpoint_unchanged(tmp: Path) -> None:
    for name in ("model.safetensors", "config.json"):
        assert (tmp / "out" / name).read_bytes() == (_checkpoint() / name).read_bytes(), name


def npz(**arrays) -> Callable[[Path], None]:
    """Set-up: TMP/walks.npz holding `arrays` (callables get a random generator)."""
    def setup(tmp: Path) -> None:
        import numpy as np

        rng = np.random.default_rng(0)
        np.savez(tmp / "walks.npz", **{k: v(rng) if callable(v) else v for k, v in arrays.items()})
    return setup


def walks(n: int = 4, t: int = 20, d: int = 2):
    """Random episodes (n, t, d) for `npz`."""
    return lambda rng: rng.normal(size=(n, t, d)).cumsum(axis=1)


def with_nan(rng):
    obs = walks()(rng)
    obs[2, 7, 1] = float("nan")
    return obs


def with_inf(rng):
    obs = walks()(rng).reshape(-1, 2)
    obs[11, 0] = float("inf")
    return obs


@contextlib.contextmanager
def minari_store(tmp: Path):
    """MINARI_DATASETS_PATH set to TMP/store for the duration."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(tmp / "store")
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH")
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def no_minari() -> str | None:
    try:
        import minari  # noqa: F401
    except ImportError:
        return "minari is not installed (pip install -e '.[gym]')"
    return None


def tiny_minari(tmp: Path) -> None:
    """Set-up: a Minari dataset 'test/tiny-v0' of dict observations in TMP/store (`minari_store`)."""
    import warnings

    import gymnasium as gym
    import minari
    import numpy as np
    from minari.data_collector import EpisodeBuffer

    rng = np.random.default_rng(0)
    buffers = [EpisodeBuffer(id=i, observations={"observation": rng.normal(size=(13, 4)).astype(np.float32)},
                             actions=rng.normal(size=(12, 2)).astype(np.float32), rewards=[0.0] * 12,
                             terminations=[False] * 12, truncations=[False] * 11 + [True], infos={})
               for i in range(3)]
    space = gym.spaces.Dict({"observation": gym.spaces.Box(-10, 10, (4,))})
    with minari_store(tmp), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Minari's advice to name an author, an e-mail, a code link...
        minari.create_dataset_from_buffers("test/tiny-v0", buffers, observation_space=space,
                                           action_space=gym.spaces.Box(-1, 1, (2,)), algorithm_name="random")


def load_minari_missing(tmp: Path) -> None:
    from cigan.domains import make_domain

    with minari_store(tmp):
        make_domain("minari:test/nowhere-v0")


def load_minari_bad_field(tmp: Path) -> None:
    from cigan.domains import make_domain

    with minari_store(tmp):
        make_domain("minari:test/tiny-v0;field=achieved_goal")


def load_without_minari(tmp: Path) -> None:
    from cigan.domains import make_domain

    saved = sys.modules.get("minari")
    sys.modules["minari"] = None  # import minari now raises ImportError, as where it is not installed
    try:
        make_domain("minari:D4RL/pointmaze/umaze-v2")
    finally:
        if saved is None:
            sys.modules.pop("minari")
        else:
            sys.modules["minari"] = saved


# ============================================================================ the cases
CASES: list[Case] = [
    # ------------------------------------------------------------------ numeric flags
    Case("flag-seed-negative-plan", "flags", "`--seed -1` (plan)", PLAN_TUNNELS + ("--seed", "-1"),
         ("--seed must be at least 0, got -1",)),
    Case("flag-seed-negative-train", "flags", "`--seed -1` (train)", TRAIN + ("--seed", "-1"),
         ("--seed must be from 0 to 2,147,483,647, got -1",)),
    Case("flag-seed-negative-data-rope", "flags", "`--seed -1` (data rope)",
         ("data", "rope", "--runs", "1", "--out", "{tmp}/rope", "--seed", "-1"), ("--seed must be at least 0",)),
    Case("flag-n-bits-40", "flags", "`--n-bits 40` (2^40 states)", TRAIN + ("--n-bits", "40"),
         ("--n-bits must be from 1 to 12, got 40",)),
    Case("flag-batch-1e9", "flags", "`--batch 1000000000`", TRAIN + ("--batch", "1000000000"),
         ("--batch must be from 1 to 65,536, got 1000000000",)),
    Case("flag-iterations-1e20", "flags", "`--iterations 1e20` (not an integer)", TRAIN + ("--iterations", "1e20"),
         ("--iterations expects an integer, got '1e20'",)),
    Case("flag-iterations-huge", "flags", "`--iterations 100000000000`", TRAIN + ("--iterations", "100000000000"),
         ("--iterations must be from 1 to 10,000,000",)),
    Case("flag-lr-g-inf", "flags", "`--lr-g inf`", TRAIN + ("--lr-g", "inf"), ("--lr-g must be a finite number",)),
    Case("flag-lr-d-nan", "flags", "`--lr-d nan`", TRAIN + ("--lr-d", "nan"), ("--lr-d must be a finite number",)),
    Case("flag-hidden-100000", "flags", "`--hidden 100000`", TRAIN + ("--hidden", "100000"),
         ("--hidden must be from 1 to 2,048, got 100000",)),
    Case("flag-seeds-three", "flags", "`--seeds three` (was tyro's box)",
         ("evaluate", "--domain", "tunnels", "--method", "no-plan", "--seeds", "three"),
         ("--seeds expects an integer, got 'three'",)),
    Case("flag-seeds-huge", "flags", "`--seeds 5000`",
         ("evaluate", "--domain", "tunnels", "--method", "no-plan", "--seeds", "5000"),
         ("--seeds must be at most 1,000",)),
    Case("flag-restarts-0", "flags", "`--restarts 0`", TRAIN + ("--restarts", "0"), ("--restarts must be at least 1",)),
    Case("flag-checkpoint-every-0", "flags", "`--checkpoint-every 0`", TRAIN + ("--checkpoint-every", "0"),
         ("--checkpoint-every must be at least 1",)),
    Case("flag-n-clusters-0", "flags", "`--n-clusters 0`",
         ("plan", "--domain", "tunnels", "--method", "kmeans", "--n-clusters", "0", "--start", "0.5,0.5", "--goal",
          "0.6,0.6"), ("--n-clusters must be at least 1",), held=True),
    Case("flag-port-70000", "flags", "`cigan explore --port 70000`", ("explore", "--port", "70000"),
         ("--port must be from 0 to 65535",)),
    Case("flag-port-negative", "flags", "`cigan explore --port -1`", ("explore", "--port", "-1"),
         ("--port must be from 0 to 65535",)),
    Case("flag-runs-0", "flags", "`cigan data rope --runs 0`", ("data", "rope", "--runs", "0", "--out", "{tmp}/rope"),
         ("--runs must be at least 1",), held=True),
    # ------------------------------------------------------------------ training and its output folder
    Case("train-diverges", "training", "`--lr-g 1e10 --lr-d 1e10`: NaN losses (was saved, exit 0)",
         TRAIN + ("--lr-g", "1e10", "--lr-d", "1e10", "--iterations", "200") + TINY,
         ("training diverged at iteration 50", "non-finite", "no checkpoint saved"), code=3,
         check=diverged_nothing_saved),
    Case("train-diverges-keeps-checkpoint", "training", "a diverging run into a folder holding a checkpoint",
         TRAIN + ("--lr-g", "1e10", "--lr-d", "1e10", "--iterations", "200") + TINY,
         ("training diverged", "the checkpoint in 'TMP/out' is unchanged"), code=3,
         setup=lambda tmp: copy_checkpoint(tmp, "out"), check=diverged_checkpoint_unchanged),
    Case("train-out-is-file", "training", "`--out` an existing file (was a traceback)", TRAIN,
         ("--out 'TMP/out' is a file, expected a checkpoint folder",), setup=write("out", "x")),
    Case("train-out-foreign-folder", "training", "`--out` a non-empty folder of other files (was overwritten)",
         TRAIN, ("is a non-empty folder that is not a Causal InfoGAN checkpoint", "--overwrite"),
         setup=write("out/notes.txt", "mine")),
    Case("train-out-rope-folder", "training", "`--out` a rope data folder (was overwritten)", TRAIN,
         ("is a non-empty folder that is not a Causal InfoGAN checkpoint",), setup=rope_folder),
    Case("train-out-missing-parent", "training", "`--out` inside a missing folder",
         ("train", "--domain", "tunnels", "--out", "{tmp}/no/such"), ("does not exist",), held=True),
    Case("train-no-domain", "training", "neither `--domain`/`--out` nor `--resume`", ("train",),
         ("--domain (or --data) and --out are required (or --resume DIR to continue a run)",)),
    Case("resume-missing", "training", "`--resume` a missing folder", ("train", "--resume", "{tmp}/nothing"),
         ("--resume 'TMP/nothing' does not exist",)),
    Case("resume-finished", "training", "`--resume` a finished checkpoint", ("train", "--resume", "{tmp}/ckpt"),
         ("has no training state to resume (it holds a finished checkpoint)",), setup=copy_checkpoint),
    Case("resume-other-settings", "training", "`--resume` with a flag that differs from the run's",
         ("train", "--resume", "{tmp}/run", "--lr-g", "0.01"),
         ("--lr-g 0.01 differs from the run being resumed (0.0003)",), setup=run_file(default_run())),
    Case("resume-run-file-list", "training", "`--resume` a folder whose run.json is a list",
         ("train", "--resume", "{tmp}/run"), ("run.json' is not a valid run file (not a JSON object but a list)",),
         setup=run_file([1, 2])),
    # ------------------------------------------------------------------ evaluate --out
    Case("evaluate-out-folder", "output", "`evaluate --out` an existing folder (failed after the run)",
         ("evaluate", "--domain", "tunnels", "--method", "no-plan", "--seeds", "1", "--out", "{tmp}"),
         ("--out 'TMP' is a folder, expected a file name",)),
    Case("evaluate-out-exists", "output", "`evaluate --out` an existing file, no `--overwrite`",
         ("evaluate", "--domain", "tunnels", "--method", "no-plan", "--seeds", "1", "--out", "{tmp}/r.json"),
         ("exists; refusing to overwrite it (add --overwrite)",), setup=write("r.json", "{}")),
    Case("evaluate-out-read-only", "output", "`evaluate --out` in a read-only folder (failed after the run)",
         ("evaluate", "--domain", "tunnels", "--method", "no-plan", "--seeds", "1", "--out", "/sys/cigan-r.json"),
         ("cannot write in folder '/sys' (Permission denied)",), skip=not_writable_sys),
    Case("evaluate-out-missing-folder", "output", "`evaluate --out` in a missing folder",
         ("evaluate", "--domain", "tunnels", "--method", "no-plan", "--seeds", "1", "--out", "{tmp}/no/r.json"),
         ("does not exist",), held=True),
    # ------------------------------------------------------------------ checkpoints
    Case("ckpt-hidden-100000", "checkpoint", "config `hidden: 100000` (allocated 40 GB first)", PLAN_CKPT,
         ("config.json", "hidden must be from 1 to 2,048, got 100000"),
         setup=edit_config(lambda c: c["config"].update(hidden=100000))),
    Case("ckpt-obs-dim-string", "checkpoint", 'config `obs_dim: "two"`', PLAN_CKPT,
         ("config.json", "field 'obs_dim' must be an integer, got 'two' (str)"),
         setup=edit_config(lambda c: c.update(obs_dim="two"))),
    Case("ckpt-n-bits-string", "checkpoint", 'config `n_bits: "4"`', PLAN_CKPT,
         ("config.json", "n_bits must be an integer, got '4' (str)"),
         setup=edit_config(lambda c: c["config"].update(n_bits="4"))),
    Case("ckpt-meta-list", "checkpoint", "config `meta` a list", PLAN_CKPT,
         ("config.json", "field 'meta' must be a JSON object, got []"), setup=edit_config(lambda c: c.update(meta=[]))),
    Case("ckpt-epsilon-string", "checkpoint", 'config `meta.planning.epsilon: "big"`', PLAN_CKPT,
         ("config.json", "field 'meta.planning.epsilon' must be a number in (0, 1], got 'big' (str)"),
         setup=edit_config(lambda c: c["meta"]["planning"].update(epsilon="big"))),
    Case("ckpt-lr-inf", "checkpoint", "config `lr_g: Infinity`", PLAN_CKPT,
         ("config.json", "lr_g must be a finite number, got inf"),
         setup=edit_config(lambda c: c["config"].update(lr_g=float("inf")))),
    Case("ckpt-extra-shape", "checkpoint", "planning table `pair_counts` of the wrong shape", PLAN_CKPT,
         ("model.safetensors", "tensor 'extra.pair_counts' has shape (3, 3), expected (16, 16)"),
         setup=edit_weights(wrong_extra_shape)),
    Case("ckpt-nan-weights", "checkpoint", "a NaN weight (was planned with, 'feasible')", PLAN_CKPT,
         ("tensor 'generator.g1.0.weight' has 1 non-finite value(s)",), setup=edit_weights(nan_weights)),
    Case("ckpt-mixed-pair", "checkpoint", "weights of another save beside the config (a kill between two writes)",
         PLAN_CKPT, ("does not match", "the two files come from different saves"),
         setup=edit_weights(other_save, rehash=False)),
    Case("ckpt-killed-after-commit", "checkpoint", "a save killed after its commit point (weights still `.next`)",
         PLAN_CKPT, ("oracle:",), code=0, setup=killed_after_commit, check=loads_the_next_weights),
    Case("ckpt-kind-other", "checkpoint", 'config `kind: "rope-classifier"`', PLAN_CKPT,
         ("field 'kind' is 'rope-classifier', expected 'causal-infogan'",),
         setup=edit_config(lambda c: c.update(kind="rope-classifier"))),
    Case("ckpt-config-list", "checkpoint", "config.json a JSON list", PLAN_CKPT,
         ("is not a valid checkpoint config (not a JSON object but a list)",), setup=lambda tmp: (
             copy_checkpoint(tmp), (tmp / "ckpt" / "config.json").write_text("[]"))),
    Case("ckpt-config-fifo", "checkpoint", "config.json a FIFO", PLAN_CKPT,
         ("checkpoint config 'TMP/ckpt/config.json' is a FIFO, expected a regular file",), setup=fifo_config,
         skip=no_fifo),
    Case("ckpt-folder-is-file", "checkpoint", "`--checkpoint` a file", PLAN_CKPT,
         ("checkpoint folder 'TMP/ckpt' is a file, expected a folder",), setup=write("ckpt", "x")),
    Case("ckpt-truncated", "checkpoint", "weights truncated to half", PLAN_CKPT, ("corrupted or truncated",),
         setup=lambda tmp: (copy_checkpoint(tmp), (tmp / "ckpt" / "model.safetensors").write_bytes(
             (_checkpoint() / "model.safetensors").read_bytes()[:5000])), held=True),
    Case("ckpt-garbage", "checkpoint", "weights garbage bytes", PLAN_CKPT, ("corrupted or truncated",),
         setup=lambda tmp: (copy_checkpoint(tmp), (tmp / "ckpt" / "model.safetensors").write_bytes(b"\xff" * 64)),
         held=True),
    Case("ckpt-config-garbage", "checkpoint", "config.json not JSON", PLAN_CKPT, ("not a valid checkpoint config",),
         setup=lambda tmp: (copy_checkpoint(tmp), (tmp / "ckpt" / "config.json").write_text("{not json")),
         held=True),
    Case("ckpt-missing-weights", "checkpoint", "model.safetensors missing", PLAN_CKPT, ("not found",),
         setup=lambda tmp: (copy_checkpoint(tmp), (tmp / "ckpt" / "model.safetensors").unlink()), held=True),
    Case("ckpt-other-domain", "checkpoint", "a tunnels checkpoint planned on door-key",
         ("plan", "--domain", "door-key", "--method", "cigan", "--checkpoint", "{tmp}/ckpt", "--start", "0.5,0.5,0",
          "--goal", "0.5,0.6,0"), ("was trained on domain 'tunnels', expected 'door-key'",), setup=copy_checkpoint,
         held=True),
    Case("ckpt-dimension-mismatch", "checkpoint", "config `hidden` not the weights' width", PLAN_CKPT,
         ("dimension mismatch",), setup=edit_config(lambda c: c["config"].update(hidden=50)), held=True),
    # ------------------------------------------------------------------ maze files
    Case("maze-bom-crlf", "maze", "a maze saved with a UTF-8 byte-order mark and CRLF line ends (was refused)",
         PLAN_MAZE + ("--json",), ('"feasible": false', "crosses wall"), code=0,
         setup=write("maze.txt", "\ufeff....\r\n.##.\r\n....\r\n....\r\n")),
    Case("maze-2000-cells", "maze", "a 2000×2000 grid", PLAN_MAZE,
         ("the grid is 2000 rows × 2000 columns, expected at most 1000 × 1000",),
         setup=write("maze.txt", grid_text(2000, 2000))),
    Case("maze-many-rectangles", "maze", "300×300 cells, 30% random walls (was 11 GiB and a MemoryError at 2000²)",
         PLAN_MAZE, ("the walls merge into more than 100 rectangles", "expected at most 100"), setup=random_walls),
    Case("maze-one-free-cell", "maze", "1000×1000 cells, one free (start sampling hung)",
         ("plan", "--domain", "maze:{tmp}/maze.txt", "--method", "kmeans", "--start", "-0.9995,0.9995", "--goal",
          "-0.9991,0.9991"), ("uniform start positions were free after", "expected at least 1/1000 free"),
         setup=one_free_cell),
    Case("maze-fifo", "maze", "`maze:FIFO` (hung)", PLAN_MAZE, ("maze file 'TMP/maze.txt' is a FIFO",),
         setup=fifo("maze.txt"), skip=no_fifo),
    Case("maze-dev-zero", "maze", "`maze:/dev/zero` (exhausted memory)",
         ("plan", "--domain", "maze:/dev/zero", "--method", "straight", "--start", "0.5,0.5", "--goal", "0.6,0.6"),
         ("maze file '/dev/zero' is a device, expected a regular file",),
         skip=lambda: None if os.path.exists("/dev/zero") else "no /dev/zero"),
    Case("maze-folder", "maze", "`maze:FOLDER`",
         ("plan", "--domain", "maze:{tmp}", "--method", "straight", "--start", "0.5,0.5", "--goal", "0.6,0.6"),
         ("maze file 'TMP' is a folder, expected a regular file",)),
    Case("maze-5-mib", "maze", "a 5 MiB maze file", PLAN_MAZE, ("is 5,242,880 bytes, expected at most 4,194,304",),
         setup=write("maze.txt", b"." * (5 << 20))),
    Case("maze-not-utf8", "maze", "a maze file that is not UTF-8", PLAN_MAZE, ("is not UTF-8 text",),
         setup=write("maze.txt", b"\xff\xfe..\n")),
    Case("maze-not-rectangular", "maze", "rows of different lengths", PLAN_MAZE, ("line 2", "rectangular"),
         setup=write("maze.txt", "....\n...\n....\n"), held=True),
    Case("maze-missing", "maze", "a missing maze file", PLAN_MAZE, ("does not exist",), held=True),
    # ------------------------------------------------------------------ your own trajectories (issue 12)
    Case("data-npz-missing-key", "data", "a .npz without an `observations` array", PLAN_DATA,
         ("has no array 'observations' (it has 'obs')", "expected 'observations' of shape (N, T, D)"),
         setup=npz(obs=walks())),
    Case("data-npz-ragged-sum", "data", "ragged episodes whose lengths do not add up", PLAN_DATA,
         ("'episode_lengths' sums to 70, expected 80",),
         setup=npz(observations=lambda rng: rng.normal(size=(80, 2)), episode_lengths=np.array([30, 30, 10]))),
    Case("data-npz-starts-decrease", "data", "episode starts that do not increase", PLAN_DATA,
         ("'episode_starts' is [0, 40, 20]", "strictly increase"),
         setup=npz(observations=lambda rng: rng.normal(size=(80, 2)), episode_starts=np.array([0, 40, 20]))),
    Case("data-npz-no-lengths", "data", "(M, D) observations with neither lengths nor starts", PLAN_DATA,
         ("needs exactly one of 'episode_lengths' or 'episode_starts'; it has neither",),
         setup=npz(observations=lambda rng: rng.normal(size=(80, 2)))),
    Case("data-npz-nan", "data", "a NaN in the observations", PLAN_DATA,
         ("1 non-finite value(s)", "episode 2, step 7, dimension 1 (nan)"), setup=npz(observations=with_nan)),
    Case("data-npz-inf", "data", "an inf in ragged observations", PLAN_DATA,
         ("non-finite", "episode 0, step 11, dimension 0 (inf)"),
         setup=npz(observations=with_inf, episode_lengths=np.array([40, 40]))),
    Case("data-npz-object", "data", "an object array (would need pickle)", PLAN_DATA,
         ("cannot be read without pickle",),
         setup=npz(observations=np.array([[0.0, 1.0], "x"], dtype=object))),
    Case("data-npz-not-npz", "data", "a text file named .npz", PLAN_DATA, ("is not a readable .npz file",),
         setup=write("walks.npz", "x,y\n0,1\n")),
    Case("data-npz-fifo", "data", "a FIFO named .npz", PLAN_DATA, ("is not a regular file",),
         setup=fifo("walks.npz"), skip=no_fifo),
    Case("data-episodes-too-short", "data", "every episode shorter than the pair horizon",
         PLAN_DATA + ("--pair-k", "5,9"), ("all 4 episode(s) are shorter than 10 observations", "lower --pair-k"),
         setup=npz(observations=walks(4, 6))),
    Case("data-dims-missing", "data", "`--dims 0,5` of 2-dimensional data", PLAN_DATA + ("--dims", "0,5"),
         ("has 2 dimension(s) (0..1), got dimension 5",), setup=npz(observations=walks())),
    Case("data-start-size", "data", "a start with 3 values for 2-dimensional data",
         ("plan", "--data", "{tmp}/walks.npz", "--method", "straight", "--start", "0,0,0", "--goal", "1,1"),
         ("start has 3 values, expected 2",), setup=npz(observations=walks())),
    Case("data-checkpoint-dims", "data", "a checkpoint of 2-dimensional observations on 3-dimensional data",
         ("plan", "--data", "{tmp}/walks.npz", "--method", "cigan", "--checkpoint", "{tmp}/ckpt", "--start",
          "0,0,0", "--goal", "1,1,1"),
         ("trained on 2-dimensional observations ('tunnels')", "has 3"),
         setup=lambda tmp: (copy_checkpoint(tmp), npz(observations=walks(d=3))(tmp))),
    Case("data-and-domain", "data", "both `--domain` and `--data`", PLAN_TUNNELS + ("--data", "{tmp}/walks.npz"),
         ("give --domain or --data, not both",)),
    Case("data-pair-k-zero", "data", "`--pair-k 0`", PLAN_DATA + ("--pair-k", "0"),
         ("--pair-k '0': expected K or A,B with 1 ≤ A ≤ B",), setup=npz(observations=walks())),
    Case("data-evaluate-one-episode", "data", "`evaluate` on a single episode (nothing held out)",
         ("evaluate", "--data", "{tmp}/walks.npz", "--method", "kmeans"), ("only one episode",),
         setup=npz(observations=walks(1))),
    Case("data-minari-not-in-store", "data", "a Minari id that is not in the store",
         words=("Minari dataset 'test/nowhere-v0' is not in the local store", "(it has: none)",
                "MINARI_DATASETS_PATH"), setup=lambda tmp: (tmp / "store").mkdir(), call=load_minari_missing,
         skip=no_minari),
    Case("data-minari-bad-field", "data", "a Minari dict observation without the field asked for",
         words=("entries 'observation'; no 'achieved_goal'", "--obs-field"), setup=tiny_minari,
         call=load_minari_bad_field, skip=no_minari),
    Case("data-minari-not-installed", "data", "`minari:ID` without the minari package",
         words=("needs the minari package, which is not installed", '.[gym]'), call=load_without_minari),
    # ------------------------------------------------------------------ rope data
    Case("rope-json-list", "rope", "a rope folder whose rope.json is a list (was a traceback)",
         words=("rope.json' must hold a JSON object (format, version, ...), got a list",), setup=rope_json_list,
         call=load_rope),
]


# ============================================================================ running a case
def snapshot(folder: Path) -> dict[str, str]:
    """Every path under `folder` with a hash of its content (FIFOs and folders by kind), to show nothing changed."""
    out = {}
    for p in sorted(folder.rglob("*")):
        rel = str(p.relative_to(folder))
        if p.is_fifo():
            out[rel] = "fifo"
        elif p.is_dir():
            out[rel] = "dir"
        else:
            out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def command(case: Case) -> str:
    if case.call is not None:
        return f"`tests/bad_inputs.py:{case.call.__name__}(TMP)` (library)"
    return "`cigan " + " ".join(a.replace("{tmp}", "TMP") for a in case.argv) + "`"


def run(case: Case, tmp: Path) -> tuple[int, str]:
    """Run `case` in the empty folder `tmp`; assert everything but the message's content; returns (exit code, the
    error line — or for code 0 the first line of stdout — with `tmp` written as TMP)."""
    from cigan.cli import main
    from cigan.errors import CiganError

    if case.setup is not None:
        case.setup(tmp)
    before = snapshot(tmp)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        if case.call is not None:
            try:
                case.call(tmp)
                code = 0
            except CiganError as e:
                print(f"error: {e}", file=sys.stderr)
                code = getattr(e, "exit_code", 2)
        else:
            code = main([a.replace("{tmp}", str(tmp)) for a in case.argv])
    out, err = out.getvalue(), err.getvalue()
    assert "Traceback" not in out + err, out + err
    assert code == case.code, (code, out, err)
    if code == 0:
        line = out.strip().splitlines()[0]
        for w in case.words:
            assert w in out, (w, out)
    else:
        errors = [ln for ln in err.splitlines() if ln.startswith("error: ")]
        assert len(errors) == 1, err
        line = errors[0]
        assert "\n" not in line
    line = line.replace(str(tmp), "TMP")
    if code != 0:
        for w in case.words:
            assert w in line, (w, line)
    if case.check is not None:
        case.check(tmp)
    else:
        assert snapshot(tmp) == before, "the command changed its input folder"
    return code, line


# ============================================================================ the table
def render(results: dict[str, tuple[int, str]]) -> str:
    lines = [
        "# Bad inputs: what each gets",
        "",
        "Generated by `tests/bad_inputs.py` from the cases that `tests/test_reliability.py` runs (each asserts the exit",
        "code, exactly one `error:` line with the words shown in the test, no traceback, and its input folder unchanged",
        "unless stated); `test_reliability.py` fails while this table is stale. TMP is the case's temporary folder.",
        "Exit status: 0 success, 2 bad input, 3 training diverged. *held*: a clean error already before issue 11.",
        "",
        "| case | input | command | exit | what it prints |",
        "|---|---|---|---|---|",
    ]
    for c in CASES:
        code, line = results[c.id]
        cell = line.replace("|", "\\|")
        lines.append(f"| `{c.id}`{' (held)' if c.held else ''} | {c.what} | {command(c).replace('|', chr(92) + '|')} "
                     f"| {code} | `{cell}` |")
    lines += [
        "",
        "Faults, tested in `tests/test_reliability.py` beside the table's cases:",
        "",
        "- `test_save_killed_at_every_step_leaves_the_old_or_the_new_checkpoint`: a checkpoint save killed (os._exit in",
        "  a forked child) before each of its file-system steps; the folder then loads as the old checkpoint or the",
        "  new one, never a mix, and the next save cleans the temporaries.",
        "- `test_resume_after_sigkill_equals_the_uninterrupted_run`: `cigan train` SIGKILLed after a periodic",
        "  training state, `cigan train --resume` finishes it; every tensor equals an uninterrupted run's, bit for bit.",
        "- `test_out_overwrite_and_one_tensorboard_folder_per_run`: `--overwrite` keeps the folder's other files,",
        "  a second run into the checkpoint needs no flag, each run has its own TensorBoard folder, the training state",
        "  is removed once the checkpoint is saved.",
        "- `test_save_refuses_non_finite_weights`: nothing is written.",
        "- `test_readme_horizons_are_the_codes`: the README's horizon numbers are `PlanarDomain.horizon`'s.",
        "",
    ]
    return "\n".join(lines)


def doc_results() -> dict[str, tuple[int, str]]:
    """The (exit code, line) of each case as docs/bad-input-matrix.md records it."""
    results = {}
    if not DOC.exists():
        return results
    for row in DOC.read_text().splitlines():
        if row.startswith("| `"):
            cells = [c.strip() for c in row.strip("|").split(" | ")]
            case_id = cells[0].split("`")[1]
            results[case_id] = (int(cells[3]), cells[4][1:-1].replace("\\|", "|"))
    return results


def main() -> None:
    results = {}
    for case in CASES:
        if case.skip is not None and (reason := case.skip()) is not None:
            results[case.id] = doc_results().get(case.id, (case.code, f"(skipped here: {reason})"))
            continue
        with tempfile.TemporaryDirectory() as tmp:
            results[case.id] = run(case, Path(tmp).resolve())
        print(f"{case.id}: {results[case.id]}", file=sys.__stderr__)
    DOC.write_text(render(results))
    print(f"wrote {DOC}", file=sys.__stderr__)


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    main()
