"""benchmarks/rope_encoding_budget.py: smaller latent-search budgets read off one long search."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from benchmark_modules import load_benchmark

from cigan.errors import CiganError
from cigan.rope import dataset
from cigan.rope.model import RopeAbstraction, RopeEncoder, rope_config

eb = load_benchmark("rope_encoding_budget")


def test_budgets_read_seeded_random_and_halving_rows_off_a_trace():
    # one image, 4 restarts, errors after 0 / 10 / 20 steps; restart 0 is the encoder's (seeded)
    trace = np.array([[[0.5, 0.9, 0.8, 0.7]],
                      [[0.4, 0.3, 0.6, 0.65]],
                      [[0.35, 0.1, 0.5, 0.6]]])
    rows = {(r["kind"], r["restarts"], r["steps"], r.get("prune_at"), r.get("keep")): r
            for r in eb.budgets(trace, [0, 10, 20])}
    assert rows["seeded", 1, 0, None, None]["rmse_mean"] == pytest.approx(0.5)  # the amortised encoder alone
    assert rows["seeded", 1, 20, None, None]["rmse_mean"] == pytest.approx(0.35)
    assert rows["seeded", 2, 20, None, None]["rmse_mean"] == pytest.approx(0.1)
    assert rows["seeded", 4, 20, None, None]["image_steps"] == 80
    assert rows["random", 2, 20, None, None]["rmse_mean"] == pytest.approx(0.1)  # restarts 1 and 2
    assert rows["random", 1, 10, None, None]["rmse_mean"] == pytest.approx(0.3)  # restart 1 alone
    assert ("random", 4, 20, None, None) not in rows  # only 3 random restarts exist
    # halving at step 10: restart 1 is best there (0.3) and ends at 0.1; cost 4·10 + 1·10
    h = rows["halving", 4, 20, 10, 1]
    assert h["rmse_mean"] == pytest.approx(0.1) and h["image_steps"] == 50
    assert rows["halving", 4, 20, 10, 2]["image_steps"] == 60


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A tiny run folder (an untrained width-4 model and encoder) and rope data of 12 runs."""
    from cigan.model.model import CausalInfoGANModel

    root = tmp_path_factory.mktemp("budget")
    torch.manual_seed(0)
    model = CausalInfoGANModel(rope_config(width=4, code_dim=3), domain_name="rope", obs_dim=64 * 64).eval()
    RopeAbstraction.from_model(model, RopeEncoder(3, model.config.noise_dim, 4).eval()).save(
        root / "runs" / "tiny" / "checkpoint")
    RopeAbstraction.from_model(model).save(root / "runs" / "no_encoder" / "checkpoint")
    dataset.save(dataset.generate(12, pokes_per_run=3, seed=0), root / "data")
    dataset.save(dataset.generate(2, pokes_per_run=3, seed=0), root / "few")
    return root


def test_rope_encoding_budget_end_to_end(run_dir, tmp_path):
    out = tmp_path / "out"
    res = eb.main(eb.Args(runs=run_dir / "runs", models=["tiny"], data=run_dir / "data", images=3, restarts=2,
                          steps=4, record=[0, 2], out=out))
    m = res["models"]["tiny"]
    assert len(m["frames"]) == 3 and m["trace"].shape == (3, 3, 2)  # record 0, 2 and the last step, 4
    assert m["dev_runs"] == [6, 7]  # before the calibration runs 8, 9 and the held-out runs 10, 11
    saved = json.loads((out / "results.json").read_text())
    assert saved["models"]["tiny"]["rows"] and (out / "table.md").read_text().startswith("## tiny")
    assert (out / "budget.png").stat().st_size > 0
    with pytest.raises(CiganError, match="record"):
        eb.main(eb.Args(runs=run_dir / "runs", models=["tiny"], data=run_dir / "data", steps=4, record=[5],
                        out=out))
    with pytest.raises(CiganError, match="no amortised encoder"):
        eb.main(eb.Args(runs=run_dir / "runs", models=["no_encoder"], data=run_dir / "data", out=out))
    with pytest.raises(CiganError, match="no dev runs \\(2 runs, 1 held out"):
        eb.main(eb.Args(runs=run_dir / "runs", models=["tiny"], data=run_dir / "few", out=out))
    with pytest.raises(CiganError, match="not found"):
        eb.main(eb.Args(runs=run_dir / "runs", models=["absent"], data=run_dir / "data", out=out))
