"""Sub-pixel rope fits: the brightness profile is measured from frames and their true states; a rope state pushed
off its frame by about a pixel is brought back to within a fraction of one; bad inputs are named errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cigan.errors import CiganError
from cigan.rope import subpixel
from cigan.rope.render import render_clean
from cigan.rope.simulator import RopeParams, curve_distance, random_shapes

P = RopeParams()
LINK = P.length / (P.n_nodes - 1)


@pytest.fixture(scope="module")
def ropes():
    rng = np.random.default_rng(11)
    states = random_shapes(rng, 40, P)
    return states, render_clean(states)


def test_the_profile_is_bright_on_the_rope_and_dark_away_from_it(ropes):
    states, frames = ropes
    prof = subpixel.estimate_profile(frames, states)
    assert prof.body.shape == prof.cap.shape and prof.body[0] > 0.9 and prof.cap[0] > 0.5
    assert prof.body[int(3.0 / prof.step)] < 0.05 and prof.body[-1] == 0.0
    assert np.all(np.diff(prof.body[5:]) <= 1e-6)  # past the core of the line, dimmer with distance
    again = subpixel.RopeProfile.from_dict(prof.to_dict())
    assert np.array_equal(again.body, prof.body) and again.step == prof.step


def test_refine_pulls_a_shifted_rope_back_onto_its_frame(ropes):
    states, frames = ropes
    prof = subpixel.estimate_profile(frames[:20], states[:20])
    test_states, test_frames = states[20:], frames[20:]
    rng = np.random.default_rng(0)
    # about a pixel off: a shift of the whole rope plus node noise (the chamfer fit's typical error)
    off = test_states + rng.normal(0, 0.6 / 64, (len(test_states), 1, 2)) + rng.normal(0, 0.3 / 64, test_states.shape)
    refined = subpixel.refine(test_frames, off, LINK, prof)
    before, after = curve_distance(off, test_states), curve_distance(refined, test_states)
    assert np.median(after) < 0.5 * np.median(before), (np.median(before), np.median(after))
    assert np.median(after) < 0.4 / 64  # under half a pixel
    # a state already on its frame stays there
    still = subpixel.refine(test_frames, test_states, LINK, prof)
    assert np.median(curve_distance(still, test_states)) < 0.3 / 64


def test_choose_takes_the_most_real_paths_under_the_shuffled_ceiling():
    from benchmark_modules import load_benchmark

    bench = load_benchmark("rope_subpixel")
    r = {"pokes": [0.1, 0.2], "residuals": [0.03, 1.0],
         "real path": {"f": {"tradeoff": [[0.5, 0.7], [0.6, 0.9]]}},
         "shuffled": {"f": {"tradeoff": [[0.0, 0.02], [0.0, 0.10]]}}}
    assert bench.choose(r, "f") == {"fit": "f", "gate": "chamfer", "one_poke": 0.1, "residual": 1.0, "real": 0.7,
                                    "shuffled": 0.02}
    assert bench.choose(r, "f", gate="either") is None  # no trade-off under that gate in this run
    r["shuffled"]["f"]["tradeoff"] = [[0.05, 0.05], [0.05, 0.1]]
    assert bench.choose(r, "f") is None


def test_bad_shapes_are_named_errors(ropes):
    states, frames = ropes
    prof = subpixel.estimate_profile(frames[:4], states[:4])
    with pytest.raises(CiganError, match="same B"):
        subpixel.refine(frames[:3], states[:2], LINK, prof)
    with pytest.raises(CiganError, match="estimate_profile needs"):
        subpixel.estimate_profile(frames[:3], states[:2])


def test_tracking_recovers_a_poked_rope_and_the_benchmark_runs_end_to_end(tmp_path):
    """benchmarks/rope_subpixel.py on a tiny data set, dev and test splits: every fit's errors, steps, replays and
    trade-off written; the tracked states are at least as close to the truth as the chamfer ones."""
    from benchmark_modules import load_benchmark
    from cigan.rope import dataset

    bench = load_benchmark("rope_subpixel")
    dataset.save(dataset.generate(60, pokes_per_run=30, seed=5), tmp_path / "data")
    common = dict(data=tmp_path / "data", n_tasks=1, calibration=tmp_path / "cal.json", calib_pairs=16, threads=1,
                  profile_frames=200, pokes=(0.12, 0.16), residuals=(0.03, 1.0))
    r = bench.main(bench.Args(**common, split="dev", out=tmp_path / "dev"))
    assert r["runs"] == list(range(28, 38)) and np.isin(np.asarray(r["tasks"]) // 31, r["runs"]).all()
    for name in ("real path", "shuffled", "crossfade", "stay then jump"):
        row = r[name]
        for fit in ("chamfer", "refined", "tracked"):
            for key in ("tradeoff", "tradeoff_either_gate"):
                t = np.asarray(row[fit][key])
                assert t.shape == (2, 2) and np.all((0 <= t) & (t <= 1))
                assert np.all(np.diff(t, axis=1) >= 0) and np.all(np.diff(t, axis=0) >= 0)  # looser passes more
            # the either gate passes every plan the chamfer gate passes
            assert np.all(np.asarray(row[fit]["gate_ok_either"]) >= np.asarray(row["gate_ok"]))
        if name in ("real path", "shuffled"):
            assert row["fit_error"]["tracked"]["median"] <= row["fit_error"]["chamfer"]["median"] + 1e-9
        else:  # synthetic frames have no true state
            assert "fit_error" not in row
    assert not any(r["crossfade"]["tracked"]["gate_ok_either"])  # a blend is not one rope under either fit
    states = np.load(tmp_path / "dev" / "states.npz")
    assert states["crossfade/tracked"].shape[:2] == (1, 10)
    assert (tmp_path / "dev" / "tradeoff.png").is_file()
    assert "crossfade: " in (tmp_path / "dev" / "table.md").read_text()
    t = bench.main(bench.Args(**common, split="test", fits=("tracked",), replay=False, out=tmp_path / "test",
                              dev_results=tmp_path / "dev" / "results.json"))
    assert set(t["runs"]) == set(range(48, 60)) and "chamfer" not in t["real path"]
    md = (tmp_path / "test" / "table.md").read_text()
    assert "| real path | tracked |" in md and ("At the thresholds chosen on dev" in md) == (
        bench.choose(r, "tracked") is not None)
    # the true states' verdicts at a dev choice (a hand-made dev trade-off: one pair, shuffled at 0)
    fake_dev = {"pokes": [0.16], "residuals": [1.0], "real path": {"tracked": {"tradeoff_either_gate": [[1.0]]}},
                "shuffled": {"tracked": {"tradeoff_either_gate": [[0.0]]}}}
    (tmp_path / "fake_dev.json").write_text(json.dumps(fake_dev))
    t = bench.main(bench.Args(data=tmp_path / "data", out=tmp_path / "test", truth_only=True,
                              dev_results=tmp_path / "fake_dev.json"))
    tf = t["truth_feasible"]
    assert tf["one_poke"] == 0.16 and len(tf["real path"]["feasible"]) == len(t["tasks"])
    true_max = np.asarray(t["real path"]["true_steps"]).max(1)
    assert np.array_equal(np.asarray(tf["real path"]["feasible"]), true_max <= 0.16)  # residual 1: steps decide
    assert "On their true states" in (tmp_path / "test" / "table.md").read_text()
    (tmp_path / "test" / "table.md").unlink()
    bench.main(bench.Args(out=tmp_path / "test", table_only=True))
    assert (tmp_path / "test" / "table.md").is_file()
    with pytest.raises(SystemExit, match="--split is dev or test"):
        bench.main(bench.Args(**common, split="train", out=tmp_path / "x"))
    with pytest.raises(SystemExit, match="the real path and shuffled among them"):
        bench.main(bench.Args(**common, controls=("real path", "crossfade"), out=tmp_path / "x"))


def test_frame_gate_passes_a_rope_at_its_state_and_rejects_a_blend(ropes):
    from benchmark_modules import load_benchmark
    from cigan.rope.check import Calibration, crossfade

    bench = load_benchmark("rope_subpixel")
    states, frames = ropes
    cal = Calibration(gate=0.2, unexplained=14.0, min_area=100.0, one_poke=0.16, stay=0.01, link=LINK)
    ok = bench.frame_gate(frames[None, :4], states[None, :4], cal)
    assert ok.shape == (1, 4) and ok.all()
    blend = crossfade(frames[0], frames[1], 3)[1]  # half of each rope
    assert not bench.frame_gate(blend[None, None], states[None, :1], cal).any()
