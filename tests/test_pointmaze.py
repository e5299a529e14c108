"""The PointMaze domain (issue 12): the oracle's walls from Gymnasium-Robotics' maze maps, data collected in MuJoCo
by Minari's own DataCollector into a temporary store and read back by the --data minari loader."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("gymnasium_robotics")
pytest.importorskip("minari")

from cigan.data import Dataset  # noqa: E402
from cigan.domains import make_domain  # noqa: E402
from cigan.domains.pointmaze import BALL_RADIUS, MAZES, SOFT_CONTACT, maze_grid  # noqa: E402


@pytest.fixture(scope="module")
def tiny_store(tmp_path_factory):
    """A store holding a short UMaze collection under the default dataset id (so the domain does not collect)."""
    import os

    from cigan.domains.pointmaze_data import collect

    store = tmp_path_factory.mktemp("store")
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(store)
    domain = make_domain("pointmaze:umaze")
    collect(domain, episodes=6, steps=60, progress=False)
    yield store
    if old is None:
        os.environ.pop("MINARI_DATASETS_PATH")
    else:
        os.environ["MINARI_DATASETS_PATH"] = old


def test_the_ball_radius_is_mujocos():
    import gymnasium as gym
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    env = gym.make(MAZES["umaze"][1])
    model = env.unwrapped.point_env.model
    geom = [model.geom(i).name for i in range(model.ngeom)].index("particle_geom")
    assert model.geom_size[geom][0] == pytest.approx(BALL_RADIUS)
    env.close()


@pytest.mark.parametrize("maze", list(MAZES))
def test_cell_centres_are_free_or_walls_as_the_map_says(maze):
    domain = make_domain(f"pointmaze:{maze}")
    grid = maze_grid(maze)
    rows, cols = np.indices(grid.shape)
    x = ((cols + 0.5) - grid.shape[1] / 2) / domain.half  # Gymnasium-Robotics' cell_rowcol_to_xy, 1 m cells
    y = (grid.shape[0] / 2 - (rows + 0.5)) / domain.half
    free = domain.is_free(np.stack([x.ravel(), y.ravel()], axis=1))
    np.testing.assert_array_equal(free, ~grid.ravel())
    # walls are grown: a point a little less than the grown radius from a free cell's wall face is not free
    assert domain.walls[0].xmax - domain.walls[0].xmin > 2 * (BALL_RADIUS - SOFT_CONTACT) / domain.half


def test_the_oracle_rejects_the_straight_line_through_the_u_and_accepts_the_way_round(tiny_store):
    d = make_domain("pointmaze:umaze")
    start, goal = np.array([-0.4, 0.4]), np.array([-0.4, -0.4])  # the U's two arms, the middle wall between
    straight = np.stack([start, goal])
    corners = np.array([start, [0.4, 0.4], [0.4, -0.4], goal])
    t = np.linspace(0, 1, 40, endpoint=False)[:, None]  # hops of 0.02, well inside any horizon
    around = np.concatenate([a + t * (b - a) for a, b in zip(corners[:-1], corners[1:])] + [goal[None]])
    v = d.check_plans(np.stack([start, start]), np.stack([goal, goal]), [straight, around])
    assert not v[0].feasible and "crosses wall" in v[0].reason
    assert v[1].feasible, v[1].reason
    assert d.reachable(start[None], goal[None])[0]


def test_collected_episodes_load_through_the_minari_source_and_lie_in_free_space(tiny_store):
    import minari

    domain = make_domain("pointmaze:umaze")
    assert domain.dataset_id in minari.list_local_datasets()
    data = Dataset.generate(domain, 0)
    assert data.trajectories.shape == (6, 61, 2) and np.all(data.lengths == 61)
    assert domain.is_free(data.observations).all()
    # the same dataset through --data minari:ID (its own scaling, no oracle)
    recorded = make_domain(f"minari:{domain.dataset_id};dims=0,1")
    assert recorded.n_episodes == 6 and recorded.obs_dim == 2
    assert 0 < domain.horizon < 1


def test_the_explorer_opens_on_pointmaze_and_judges_clicked_plans(tiny_store, tmp_path):
    from explorer.layout import MapLayout
    from explorer.registry import ModelRegistry
    from explorer.session import TabState, plan_all

    name = "pointmaze:umaze"
    reg = ModelRegistry(n_clusters=4, cache_dir=tmp_path, extra_domains=[name])
    try:
        domain = reg.domain(name)
        layout, state = MapLayout(domain), TabState(name, ["kmeans", "replay-graph"])
        down = np.array([0.0, 0.0, -1.0])
        assert "inside wall" in state.click(domain, layout.pick(np.array([layout.centres_x[0], 0.0, 3.0]), down)).message
        models = [(m, reg.label(m, name), reg.get(name, m)) for m in state.methods]
        plans = plan_all(domain, models, np.array([-0.4, 0.4]), np.array([-0.4, -0.4]))
        assert all(p.headline in ("feasible", "infeasible", "no plan") for p in plans)
        assert all(p.verdict.measured for p in plans)
    finally:
        reg.close()
