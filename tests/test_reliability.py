"""Reliability (issue 11): every bad input of tests/bad_inputs.py gets its one-line error and leaves its folder
unchanged, the docs/bad-input-matrix.md table is what these cases print, checkpoints are one unit against a kill at
any step of a save, `cigan train --resume` after a SIGKILL equals the uninterrupted run, and --out folders and
TensorBoard runs are kept apart."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from safetensors.torch import load as st_load

from bad_inputs import CASES, DOC, ROOT, command, doc_results, render, run
from cigan.cli import main
from cigan.domains import make_domain
from cigan.errors import CiganError
from cigan.model import checkpoint
from cigan.model.config import TrainConfig
from cigan.model.train import build_model

DOCUMENTED = doc_results()


# ============================================================================ the matrix
@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case, tmp_path):
    if case.skip is not None and (reason := case.skip()) is not None:
        pytest.skip(reason)
    code, line = run(case, tmp_path.resolve())
    assert DOCUMENTED.get(case.id) == (code, line), \
        f"docs/bad-input-matrix.md is stale for {case.id!r}: run .venv/bin/python tests/bad_inputs.py"


def test_the_matrix_document_lists_every_case_as_the_cases_say():
    assert set(DOCUMENTED) == {c.id for c in CASES}, "run .venv/bin/python tests/bad_inputs.py"
    assert DOC.read_text() == render(DOCUMENTED), "run .venv/bin/python tests/bad_inputs.py"
    for c in CASES:
        assert command(c) in DOC.read_text()


# ============================================================================ checkpoints: one unit
def _model(seed: int, residual: bool):
    return build_model(make_domain("tunnels"), TrainConfig(hidden=8, seed=seed, residual=residual,
                                                           critic_iterations=0))


def _same(model, loaded) -> bool:
    a, b = model.state_dict(), loaded.state_dict()
    return model.config == loaded.config and all(torch.equal(a[k], b[k]) for k in a)


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name not in ("model.safetensors", "config.json"))


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork to kill a save mid-way")
def test_save_killed_at_every_step_leaves_the_old_or_the_new_checkpoint(tmp_path):
    """A child process saves the new checkpoint over the old one and dies (os._exit, like SIGKILL: no clean-up)
    just before its k-th file-system step (fsync / rename), for every k; the folder then loads as exactly the old
    or exactly the new model (the issue's case: a --no-residual config beside residual weights), and a later
    save leaves no temporaries."""
    old, new = _model(0, True), _model(1, False)
    outcomes = []
    for k in range(20):
        folder = tmp_path / f"k{k}"
        checkpoint.save(old, folder)
        pid = os.fork()
        if pid == 0:  # the child: count fsync/replace calls, die before the k-th
            calls = [0]

            def dying(real):
                def step(*args, **kwargs):
                    calls[0] += 1
                    if calls[0] > k:
                        os._exit(9)
                    return real(*args, **kwargs)
                return step
            os.fsync, os.replace = dying(os.fsync), dying(os.replace)
            try:
                checkpoint.save(new, folder)
            finally:
                os._exit(0 if calls[0] <= k else 9)
        _, status = os.waitpid(pid, 0)
        finished = os.waitstatus_to_exitcode(status) == 0
        loaded = checkpoint.load(folder, "tunnels").model
        is_old, is_new = _same(old, loaded), _same(new, loaded)
        assert is_old != is_new, f"killed before step {k}: neither the old nor the new checkpoint"
        outcomes.append("new" if is_new else "old")
        if finished:
            assert is_new and _leftovers(folder) == []
            break
        checkpoint.save(new, folder)  # the next save finishes or drops what the killed one left
        assert _same(new, checkpoint.load(folder, "tunnels").model) and _leftovers(folder) == []
    assert finished, "the save never completed within 20 steps"
    assert "old" in outcomes and "new" in outcomes[:-1], outcomes  # killed both before and after the commit point


def test_save_refuses_non_finite_weights(tmp_path):
    model = _model(0, True)
    with torch.no_grad():
        next(model.generator.parameters())[0, 0] = float("inf")
    with pytest.raises(CiganError, match="non-finite value"):
        checkpoint.save(model, tmp_path / "ckpt")
    assert not (tmp_path / "ckpt").exists()


def test_stale_temporaries_are_removed_by_the_next_save(tmp_path):
    model = _model(0, True)
    checkpoint.save(model, tmp_path)
    for junk in (".model.safetensors.abc123.tmp", ".config.json.xyz.tmp", "model.safetensors.next"):
        (tmp_path / junk).write_bytes(b"half")
    checkpoint.save(model, tmp_path)
    assert _leftovers(tmp_path) == []
    assert _same(model, checkpoint.load(tmp_path).model)


def test_a_float16_checkpoint_stores_the_matrices_at_half_and_loads_at_float32(tmp_path):
    """storage="float16" (the shipped rope model's): matrices on disk at half precision, biases and 1-d tensors
    as they were; loaded back at float32 within float16's rounding; a wrong storage is refused by name."""
    model = _model(0, True)
    checkpoint.save(model, tmp_path / "full")
    checkpoint.save(model, tmp_path / "half", storage="float16", extras={"table": torch.ones(3, 2)})
    stored = st_load((tmp_path / "half" / "model.safetensors").read_bytes())
    state = model.state_dict()
    assert {k: v.dtype for k, v in stored.items() if not k.startswith("extra.")} == {
        k: torch.float16 if v.dtype == torch.float32 and v.ndim >= 2 else v.dtype for k, v in state.items()}
    assert stored["extra.table"].dtype == torch.float16
    info = json.loads((tmp_path / "half" / "config.json").read_text())
    assert info["storage"] == "float16" and "storage" not in json.loads((tmp_path / "full" / "config.json").read_text())
    loaded = checkpoint.load(tmp_path / "half", "tunnels")
    back = loaded.model.state_dict()
    assert all(back[k].dtype == v.dtype for k, v in state.items())
    assert loaded.extras["table"].dtype == torch.float32
    for k, v in state.items():
        if v.is_floating_point():
            torch.testing.assert_close(back[k], v, rtol=1e-3, atol=1e-4, msg=k)
    assert not all(torch.equal(back[k], v) for k, v in state.items())  # it did round
    with pytest.raises(CiganError, match="storage must be one of float32, float16, got 'int8'"):
        checkpoint.save(model, tmp_path / "bad", storage="int8")
    info["storage"] = "bfloat16"
    (tmp_path / "half" / "config.json").write_text(json.dumps(info))
    with pytest.raises(CiganError, match="field 'storage' must be one of float32, float16, got 'bfloat16'"):
        checkpoint.load(tmp_path / "half")
    with torch.no_grad():
        next(model.generator.parameters()).view(-1)[0] = 1e6
    with pytest.raises(CiganError, match="exceeds float16's range"):
        checkpoint.save(model, tmp_path / "big", storage="float16")
    assert not (tmp_path / "bad").exists() and not (tmp_path / "big").exists()


# ============================================================================ training: resume, folders
TINY_RUN = ["--domain", "tunnels", "--iterations", "300", "--log-every", "50", "--checkpoint-every", "100",
            "--hidden", "16", "--batch", "32", "--critic-iterations", "3"]


def _tensors(folder: Path) -> dict[str, torch.Tensor]:
    return st_load((folder / "model.safetensors").read_bytes())


def _state_iteration(path: Path) -> int:
    data = path.read_bytes()
    return int(json.loads(data[8:8 + int.from_bytes(data[:8], "little")])["__metadata__"]["iteration"])


def test_resume_after_sigkill_equals_the_uninterrupted_run(tmp_path, capsys):
    """`cigan train` in a subprocess is SIGKILLed as soon as its first periodic training state exists (iteration
    100 of 300); `--resume` finishes it, through the GAN and the critic phase; every saved tensor (G, D, Q, T, the
    critic, the planning tables) equals an uninterrupted run's, bit for bit."""
    killed = tmp_path / "killed"
    state = killed / "train-state" / "restart0.safetensors"
    proc = subprocess.Popen([sys.executable, "-m", "cigan.cli", "train", *TINY_RUN, "--out", str(killed)],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 300
        while not state.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert proc.poll() is None, f"the run ended before it could be killed: {proc.stderr.read().decode()[-2000:]}"
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert state.exists() and not (killed / "config.json").exists()  # killed mid-run: no checkpoint yet
    assert 100 <= _state_iteration(state) < 300

    assert main(["train", "--resume", str(killed)]) == 0
    assert "saved" in capsys.readouterr().out
    assert not (killed / "train-state").exists()  # finished: nothing left to resume
    reference = tmp_path / "reference"
    assert main(["train", *TINY_RUN, "--out", str(reference)]) == 0
    a, b = _tensors(killed), _tensors(reference)
    assert a.keys() == b.keys()
    different = [k for k in a if a[k].numpy().tobytes() != b[k].numpy().tobytes()]  # bit for bit, NaN too
    assert different == [], different
    tb = list((killed / "tensorboard").iterdir())
    assert len(tb) == 1  # the resumed run logged on into the run's own TensorBoard folder


def test_out_overwrite_and_one_tensorboard_folder_per_run(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    args = ["train", "--domain", "tunnels", "--out", str(out), "--iterations", "20", "--log-every", "10",
            "--hidden", "8", "--critic-iterations", "0"]
    assert main(args + ["--overwrite"]) == 0
    assert main(args) == 0  # now a checkpoint of this kind: written again without --overwrite
    capsys.readouterr()
    assert (out / "notes.txt").read_text() == "mine"
    assert len(list((out / "tensorboard").iterdir())) == 2
    assert not (out / "train-state").exists()
    assert checkpoint.load(out, "tunnels").model.config.iterations == 20


def test_evaluate_out_is_written_whole_and_leaves_no_temporary(tmp_path, capsys):
    out = tmp_path / "r.json"
    out.write_text("{}")
    argv = ["evaluate", "--domain", "tunnels", "--method", "no-plan", "--seeds", "1", "--out", str(out)]
    assert main(argv + ["--overwrite"]) == 0
    capsys.readouterr()
    assert json.loads(out.read_text())["method"] == "no-plan"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


# ============================================================================ the README
def test_readme_horizons_are_the_codes():
    text = (ROOT / "README.md").read_text()
    m = re.search(r"in the reference data \(seed 0\): ([\d.]+) on tunnels, ([\d.]+) on door-key \(and rescaled "
                  r"door-key:\s+positions only\), ([\d.]+) to ([\d.]+) on the shipped mazes", text)
    assert m, "the README's horizon sentence changed"
    assert float(m[1]) == round(make_domain("tunnels").horizon, 3)
    assert float(m[2]) == round(make_domain("door-key").horizon, 3) == round(make_domain("rescaled-door-key").horizon, 3)
    mazes = [round(make_domain(f"maze:{p.stem}").horizon, 3) for p in sorted((ROOT / "assets" / "mazes").glob("*.txt"))]
    assert (float(m[3]), float(m[4])) == (min(mazes), max(mazes))
