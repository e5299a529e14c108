"""Domains: random walks obey the oracle's dynamics, data is reproducible, mazes parse strictly, user
observations are validated."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cigan.data import Dataset
from cigan.domains import PAPER_DOMAINS, make_domain
from cigan.domains.maze import grid_walls, load_maze, parse_grid
from cigan.errors import CiganError
from cigan.geometry import points_in_rects, segments_hit_discs, segments_hit_rects

N_WALKS, WALK_LENGTH = 50, 30
WALK_DOMAINS = ["tunnels", "door-key", "rescaled-door-key", "maze:serpentine", "maze:four-rooms"]


def walk_lengths(traj: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.diff(traj[..., :2], axis=1), axis=-1).sum(axis=1)


# ============================================================================ random walks vs the oracle
@pytest.mark.parametrize("name", WALK_DOMAINS)
@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_random_walks_pass_the_oracle_step_by_step(get_domain, name, seed):
    """Every walk, taken as a plan from its first to its last observation, is feasible: no step touches a
    wall, leaves the map, crosses the door without the key, drops the key or picks it up away from the disc."""
    domain = get_domain(name)
    traj = domain.sample_trajectories(N_WALKS, WALK_LENGTH, seed=seed)
    assert traj.shape == (N_WALKS, WALK_LENGTH, domain.obs_dim) and traj.dtype == np.float64
    verdicts = domain.check_plans(traj[:, 0], traj[:, -1], list(traj), reachable=np.ones(N_WALKS, bool))
    bad = [(i, v.reason) for i, v in enumerate(verdicts) if not v.feasible]
    assert not bad, bad[:3]
    np.testing.assert_allclose([v.length for v in verdicts], walk_lengths(traj))
    # and directly against the geometry: no step touches any wall
    a, b = traj[:, :-1].reshape(-1, domain.obs_dim), traj[:, 1:].reshape(-1, domain.obs_dim)
    assert not segments_hit_rects(a, b, domain.wall_rects).any()


@pytest.mark.parametrize("name", ["tunnels", "maze:serpentine", "maze:four-rooms"])
@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_random_walks_stay_in_free_space_and_ground_truth_agrees(get_domain, name, seed):
    domain = get_domain(name)
    traj = domain.sample_trajectories(N_WALKS, WALK_LENGTH, seed=seed)
    assert domain.is_free(traj.reshape(-1, domain.obs_dim)).all()
    # the walk itself is a path: its end is reachable, and no shorter than the geodesic
    shortest = domain.shortest_length(traj[:, 0], traj[:, -1])
    assert np.isfinite(shortest).all()
    assert np.all(shortest <= walk_lengths(traj) + 1e-3)


@pytest.mark.parametrize("name", ["door-key", "rescaled-door-key"])
@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_door_key_walks_key_flag_dynamics(get_domain, name, seed):
    domain = get_domain(name)
    traj = domain.sample_trajectories(N_WALKS, WALK_LENGTH, seed=seed)
    key = traj[..., 2]
    assert np.all((key == 0.0) | (key == domain.key_scale))
    assert np.all(key[:, 0] == 0.0)  # every walk starts without the key
    assert (key[:, -1] > 0).any()  # about half of the walks pick it up, so the checks below bite
    assert np.all(np.diff(key, axis=1) >= 0)  # never dropped
    a, b = traj[:, :-1].reshape(-1, 3), traj[:, 1:].reshape(-1, 3)
    touches = segments_hit_discs(a, b, np.array([[0.7, 0.7]]), np.array([0.2]))[:, 0]
    turns_on = (a[:, 2] == 0) & (b[:, 2] > 0)
    assert np.all(touches[turns_on])  # turns on only on a step that touches the disc
    assert np.all(b[touches, 2] > 0)  # and every step that touches the disc ends with the key
    door = segments_hit_rects(a, b, np.array([domain.door.rect]))[:, 0]
    assert np.all(a[door, 2] > 0)  # the door is crossed only with the key
    assert domain.is_free(traj.reshape(-1, 3)).all()


@pytest.mark.parametrize("name", ["door-key", "rescaled-door-key"])
@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_door_key_walks_agree_with_ground_truth(get_domain, name, seed):
    domain = get_domain(name)
    traj = domain.sample_trajectories(N_WALKS, WALK_LENGTH, seed=seed)
    assert domain.is_free(traj[:, 0]).all()
    shortest = domain.shortest_length(traj[:, 0], traj[:, -1])
    assert np.isfinite(shortest).all()
    assert np.all(shortest <= walk_lengths(traj) + 0.02)  # 0.02: the documented rim discretisation


def test_door_key_sample_starts_are_free_states(door_key):
    starts = door_key.sample_starts(400, np.random.default_rng(0))
    obs = np.concatenate([starts, np.zeros((len(starts), 1))], axis=1)
    assert door_key.is_free(obs).all()


def test_door_key_every_walk_end_is_reachable_from_its_start(door_key):
    traj = door_key.sample_trajectories(200, 2, seed=0)
    assert door_key.reachable(traj[:, 0], traj[:, -1]).all()


# ============================================================================ reproducibility and pairs
@pytest.mark.parametrize("name", WALK_DOMAINS)
def test_walks_identical_for_a_seed_and_different_across_seeds(get_domain, name):
    domain = get_domain(name)
    a = domain.sample_trajectories(N_WALKS, WALK_LENGTH, seed=11)
    b = domain.sample_trajectories(N_WALKS, WALK_LENGTH, seed=11)
    c = domain.sample_trajectories(N_WALKS, WALK_LENGTH, seed=12)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_default_walk_size_comes_from_the_domain(tunnels):
    traj = tunnels.sample_trajectories(seed=0)
    assert traj.shape == (tunnels.n_trajectories, tunnels.trajectory_length, 2)


def test_dataset_generate_is_identical_for_a_seed(tunnels):
    a, b, c = Dataset.generate(tunnels, 3), Dataset.generate(tunnels, 3), Dataset.generate(tunnels, 4)
    for field in ("trajectories", "o", "o_next", "index"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    assert a.seed == 3
    assert not np.array_equal(a.trajectories, c.trajectories)
    assert a.observations.shape == (tunnels.n_trajectories * tunnels.trajectory_length, 2)
    # the pairs are the trajectories' observations k steps apart
    i, t, tk = a.index.T
    assert np.array_equal(a.o, a.trajectories[i, t]) and np.array_equal(a.o_next, a.trajectories[i, tk])


@pytest.mark.parametrize("name", ["tunnels", "door-key"])
def test_training_pairs_offsets_lie_in_k_range(get_domain, name):
    domain = get_domain(name)
    traj = domain.sample_trajectories(N_WALKS, WALK_LENGTH, seed=1)
    o, o_next, index = domain.training_pairs(traj, seed=2)
    k = index[:, 2] - index[:, 1]
    lo, hi = domain.k_range
    assert k.min() >= lo and k.max() <= hi
    assert set(np.unique(k).tolist()) == set(range(lo, hi + 1))  # every offset is used
    assert np.all(index[:, 2] < WALK_LENGTH)
    assert np.array_equal(o, traj[index[:, 0], index[:, 1]])
    assert np.array_equal(o_next, traj[index[:, 0], index[:, 2]])
    o2, _, index2 = domain.training_pairs(traj, seed=2)
    assert np.array_equal(index, index2) and np.array_equal(o, o2)


def test_horizon_bounds_the_data_k_max_steps_apart(tunnels):
    traj = tunnels.sample_trajectories(seed=0)
    kmax = tunnels.k_range[1]
    jumps = np.linalg.norm(traj[:, kmax:] - traj[:, :-kmax], axis=-1)
    assert tunnels.horizon == pytest.approx(jumps.max())
    assert 0.3 < tunnels.horizon < 1.5


# ============================================================================ user observations
@pytest.mark.parametrize("name, obs, words", [
    ("tunnels", [0.5, 0.5, 0.0], "has 3 values, expected 2"),
    ("tunnels", [0.5], "has 1 values"),
    ("tunnels", [1.5, 0.0], "outside the map"),
    ("tunnels", [0.0, -1.01], "outside the map"),
    ("tunnels", [0.0, 0.5], "inside wall 'top divider'"),
    ("tunnels", [0.5, -0.1], "inside wall 'meridian'"),
    ("tunnels", [np.nan, 0.5], "not finite"),
    ("door-key", [0.5, 0.5], "has 2 values, expected 3"),
    ("door-key", [0.5, 0.5, 0.5], "key flag is 0.5"),
    ("door-key", [-0.55, 0.0, 0.0], "inside the door"),
    ("door-key", [0.7, 0.7, 0.0], "inside the key region"),
    ("door-key", [0.0, 0.0, 1.0], "inside wall 'wall (right part)'"),
    ("rescaled-door-key", [0.5, 0.5, 1.0], "expected 0 or 0.1"),
])
def test_check_observation_names_the_problem(get_domain, name, obs, words):
    with pytest.raises(CiganError) as e:
        get_domain(name).check_observation(np.array(obs), "start")
    assert words in str(e.value)
    assert str(e.value).startswith("start")


@pytest.mark.parametrize("name, obs", [("tunnels", [0.5, 0.5]), ("tunnels", [1.0, -1.0]),
                                       ("door-key", [-0.55, 0.0, 1.0]), ("door-key", [0.7, 0.7, 1.0]),
                                       ("rescaled-door-key", [0.5, 0.5, 0.1])])
def test_check_observation_accepts_free_states(get_domain, name, obs):
    out = get_domain(name).check_observation(np.array(obs))
    np.testing.assert_array_equal(out, obs)


def test_make_domain_names(get_domain):
    assert [get_domain(n).name for n in PAPER_DOMAINS] == list(PAPER_DOMAINS)
    assert get_domain("tunnels").obs_dim == 2 and get_domain("door-key").obs_dim == 3
    with pytest.raises(CiganError, match="unknown domain 'tunnel'"):
        make_domain("tunnel")


# ============================================================================ mazes
GRID = "..#.\n.##.\n....\n#...\n"


def test_parse_grid_hash_dot_and_one_zero_are_equivalent():
    a = parse_grid(GRID)
    b = parse_grid(GRID.replace("#", "1").replace(".", "0"))
    c = parse_grid("0010\n.11.\n0..0\n1...\n")  # mixed
    assert a.dtype == bool and a.shape == (4, 4)
    assert np.array_equal(a, b) and np.array_equal(a, c)
    assert a.tolist()[0] == [False, False, True, False]


def test_parse_grid_tolerates_trailing_whitespace_and_blank_lines():
    assert np.array_equal(parse_grid("..#.  \r\n.##.\t\n....\n#...\n\n\n"), parse_grid(GRID))


@pytest.mark.parametrize("text, words", [
    ("...\n..\n...\n", ["line 2", "2 cells", "expected 3", "rectangular"]),
    ("...\n...\n....\n", ["line 3", "4 cells"]),
    ("##\n##\n", ["no free cell"]),
    ("111\n", ["no free cell"]),
    ("...\n.x.\n", ["line 2, column 2", "'x'", "not allowed"]),
    ("..\n. \n.\t\n", ["line 2", "1 cells"]),  # trailing spaces are stripped, so the row is short
    ("...\n. .\n", ["line 2, column 2", "' '"]),
    ("", ["empty"]),
    ("\n\n  \n", ["empty"]),
])
def test_parse_grid_errors_name_the_problem(text, words):
    with pytest.raises(CiganError) as e:
        parse_grid(text, "maze.txt")
    msg = str(e.value)
    assert msg.startswith("maze.txt: ")
    for w in words:
        assert w in msg, (w, msg)


def test_load_maze_empty_and_missing_files(tmp_path):
    empty = tmp_path / "empty.txt"
    empty.write_text("")
    with pytest.raises(CiganError, match="empty"):
        load_maze(empty)
    with pytest.raises(CiganError, match="does not exist"):
        load_maze(tmp_path / "missing.txt")
    with pytest.raises(CiganError, match="does not exist"):
        make_domain(f"maze:{tmp_path / 'missing.txt'}")
    with pytest.raises(CiganError, match="is a folder, expected a regular file"):
        load_maze(tmp_path)
    binary = tmp_path / "binary.txt"
    binary.write_bytes(b"\xff\xfe\x00..")
    with pytest.raises(CiganError):
        load_maze(binary)


def cell_centres(rows: int, cols: int) -> np.ndarray:
    """(rows, cols, 2) centres of the grid cells in map coordinates, row 0 at the top."""
    ys = 1 - (np.arange(rows) + 0.5) * 2 / rows
    xs = -1 + (np.arange(cols) + 0.5) * 2 / cols
    return np.stack(np.meshgrid(xs, ys), axis=-1)


def assert_walls_cover_exactly(grid: np.ndarray) -> None:
    rows, cols = grid.shape
    walls = grid_walls(grid)
    rects = np.array([w.rect for w in walls], dtype=float).reshape(-1, 4)
    centres = cell_centres(rows, cols).reshape(-1, 2)
    inside = points_in_rects(centres, rects).any(axis=1).reshape(rows, cols)
    assert np.array_equal(inside, grid)
    # the rectangles do not overlap: their areas add up to the wall cells' area
    area = ((rects[:, 1] - rects[:, 0]) * (rects[:, 3] - rects[:, 2])).sum()
    assert area == pytest.approx(grid.sum() * 4 / (rows * cols))
    assert len(walls) <= grid.sum()


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 8).flatmap(lambda r: st.integers(1, 8).flatmap(
    lambda c: st.lists(st.lists(st.booleans(), min_size=c, max_size=c), min_size=r, max_size=r))))
def test_grid_walls_cover_exactly_the_wall_cells(rows):
    assert_walls_cover_exactly(np.array(rows, dtype=bool))


def test_grid_walls_on_a_hand_grid_and_row_0_is_at_the_top():
    grid = parse_grid("#.\n..\n")
    (wall,) = grid_walls(grid)
    assert wall.rect == pytest.approx((-1.0, 0.0, 0.0, 1.0))  # top-left quarter: y ≈ +1 is row 0
    grid = parse_grid("....\n....\n####\n")
    (wall,) = grid_walls(grid)  # one row of wall cells merges into one rectangle
    assert wall.rect == pytest.approx((-1.0, 1.0, -1.0, -1 / 3))
    assert_walls_cover_exactly(parse_grid(GRID))


def test_maze_domain_uses_the_grid(tmp_path):
    path = tmp_path / "ring.txt"
    path.write_text("...\n.#.\n...\n")  # one wall cell in the middle: x, y ∈ [-1/3, 1/3]
    maze = make_domain(f"maze:{path}")
    assert maze.name == f"maze:{path}" and maze.obs_dim == 2
    assert not maze.is_free(np.array([[0.0, 0.0]]))[0] and maze.is_free(np.array([[0.5, 0.5]]))[0]
    d = maze.shortest_length(np.array([[-0.5, 0.0]]), np.array([[0.5, 0.0]]))[0]
    assert d == pytest.approx(2 * math.hypot(0.5 - 1 / 3, 1 / 3) + 2 / 3, abs=1e-3)  # round two corners
    split = tmp_path / "split.txt"
    split.write_text("...\n###\n...\n")
    maze = load_maze(split)
    assert not maze.reachable(np.array([[0.0, 0.8]]), np.array([[0.0, -0.8]]))[0]
    assert maze.reachable(np.array([[-0.8, 0.8]]), np.array([[0.8, 0.8]]))[0]


def test_maze_hash_and_one_files_give_the_same_domain(tmp_path):
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    a.write_text(GRID)
    b.write_text(GRID.replace("#", "1").replace(".", "0"))
    assert load_maze(a).walls == load_maze(b).walls


@pytest.mark.parametrize("name", ["serpentine", "four-rooms", "spiral"])
def test_shipped_mazes_load_by_bare_name(get_domain, name):
    maze = get_domain(f"maze:{name}")
    assert maze.name == f"maze:{name}"
    assert maze.walls and maze.obs_dim == 2
    assert "100×100" in maze.description
    rng = np.random.default_rng(0)
    starts = maze.sample_starts(20, rng)
    assert maze.is_free(starts).all()


def test_shipped_domains_are_the_shipped_checkpoints():
    """One list of the shipped 2D models (assets/models/shipped.json), and each of its domains has its folder."""
    from cigan.domains import ASSETS, shipped_domains, shipped_model

    names = shipped_domains()
    assert {"tunnels", "door-key", "rescaled-door-key"} <= set(names)
    assert all((shipped_model(d) / "model.safetensors").is_file() or (shipped_model(d) / "config.json").is_file()
               for d in names)
    folders = {p.name for p in (ASSETS / "models").glob("*-cigan")} - {"rope-cigan"}  # the image model: its own
    assert folders == {shipped_model(d).name for d in names}
