"""The shipped Causal InfoGAN checkpoints plan exactly as they did when `tests/data/shipped_plans.npz` was written
(the data protocol's decoders "routes" and "edges", and the imagined protocol, on the first 100 dev pairs of each
domain): refactoring the planner must not change a single waypoint. The file was written by
`python tests/test_shipped_plans.py` when the shipped models were replaced by the imagined benchmark's
(`benchmarks/ship_models.py`, 2026-12-19); rerun it only when a change of plans is intended."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

REFERENCE = Path(__file__).parent / "data" / "shipped_plans.npz"
MODELS = Path(__file__).resolve().parents[1] / "assets" / "models"
CASES = [("tunnels", "tunnels-cigan"), ("door-key", "door-key-cigan"), ("maze:serpentine", "maze-serpentine-cigan")]
DECODERS = ("routes", "edges", "imagined")
"""The data protocol's two decoders, and the imagined protocol (its own graph and decoder)."""
N_PAIRS = 100


def shipped_plans(domain_name: str, folder: str | Path, decoder: str) -> list[np.ndarray | None]:
    """Plans of a checkpoint (a shipped one's folder name, or a path) on the first N_PAIRS dev pairs."""
    from cigan.causal_infogan import CausalInfoGAN
    from cigan.domains import make_domain
    from cigan.evaluation.pairs import evaluation_set

    domain = make_domain(domain_name)
    dev = evaluation_set(domain, "dev")
    options = {"protocol": "imagined"} if decoder == "imagined" else {"protocol": "data", "decoder": decoder}
    model = CausalInfoGAN.load(MODELS / folder, domain, **options)
    return model.plan_observations(dev.starts[:N_PAIRS], dev.goals[:N_PAIRS])


def reference(domain_name: str, decoder: str) -> tuple[np.ndarray, np.ndarray]:
    with np.load(REFERENCE) as ref:
        return ref[key(domain_name, decoder) + "_points"], ref[key(domain_name, decoder) + "_sizes"]


def pack(plans: list[np.ndarray | None]) -> tuple[np.ndarray, np.ndarray]:
    """(all waypoints stacked, per plan its number of waypoints or -1 for "no plan")."""
    sizes = np.array([-1 if p is None else len(p) for p in plans])
    kept = [p for p in plans if p is not None]
    return (np.concatenate(kept) if kept else np.zeros((0, 2))), sizes


def key(domain_name: str, decoder: str) -> str:
    return f"{domain_name.replace(':', '-')}_{decoder}"


@pytest.mark.parametrize("decoder", DECODERS)
@pytest.mark.parametrize("domain_name,folder", CASES, ids=[c[0] for c in CASES])
def test_shipped_checkpoints_plan_as_before(domain_name, folder, decoder):
    points, sizes = reference(domain_name, decoder)
    got_points, got_sizes = pack(shipped_plans(domain_name, folder, decoder))
    np.testing.assert_array_equal(got_sizes, sizes)
    np.testing.assert_array_equal(got_points, points)


def test_the_first_layout_of_the_planning_tables_still_loads():
    """Checkpoints saved before `PlanningTables.to_arrays` hold the first layout (walks flattened as
    "route_points", labels as floats, the walk length as "route_length"); it reads back as the same tables."""
    from cigan.causal_infogan import CausalInfoGAN
    from cigan.domains import make_domain
    from cigan.planning.tables import PlanningTables

    domain_name, folder = CASES[0]
    tables = CausalInfoGAN.load(MODELS / folder, make_domain(domain_name)).planning_tables_
    r = tables.routes
    legacy = {"pair_counts": tables.pair_counts.astype(np.float32), "route_points": r.walks.reshape(-1, r.walks.shape[2]),
              "route_labels": r.labels.reshape(-1).astype(np.float32), "route_length": np.array([r.walks.shape[1]]),
              "state_counts": tables.pair_counts.sum(1),
              **{k: getattr(r, k) for k in ("state_means", "exits", "entries", "crossings", "crossing_entries")}}
    again = PlanningTables.from_arrays(legacy)
    np.testing.assert_array_equal(again.pair_counts, tables.pair_counts)
    for k, v in tables.routes.to_arrays().items():
        np.testing.assert_array_equal(again.routes.to_arrays()[k], v)


if __name__ == "__main__":
    arrays = {}
    for domain_name, folder in CASES:
        for decoder in DECODERS:
            points, sizes = pack(shipped_plans(domain_name, folder, decoder))
            arrays[key(domain_name, decoder) + "_points"], arrays[key(domain_name, decoder) + "_sizes"] = points, sizes
            print(domain_name, decoder, f"{(sizes < 0).sum()} no plan, {len(points)} waypoints")
    REFERENCE.parent.mkdir(exist_ok=True)
    np.savez_compressed(REFERENCE, **arrays)
    print(f"wrote {REFERENCE}")
