"""PointMaze (Gymnasium-Robotics on MuJoCo) as a domain with an exact oracle: `pointmaze:umaze|medium|large`.

Training data: episodes of the MuJoCo ball rolled out with random actions held for several steps
(`cigan.domains.pointmaze_data`), saved in the local Minari store by Minari's own DataCollector and read back by
the same loader as `--data minari:ID` (`cigan.sources.minari_store`), the ball's (x, y) only. The first use of a
maze collects its default dataset (≤ 2 minutes on 2 cores; `python -m cigan.domains.pointmaze_data` does it
ahead). One dataset serves every seed: the seed draws the training pairs and the model, not the data.

Geometry: the maze map of Gymnasium-Robotics (cells of `maze_size_scaling` = 1 m, 1 = wall, row 0 at the top) in
network units, one scale for both axes: metres / HALF, HALF = half the longer side of the map, so the map spans
[-1, 1] along its longer side (a strip outside a non-square map is wall). Walls are the map's wall cells merged
into rectangles (`cigan.domains.maze.grid_walls`) and grown by the ball's radius, less the depth to which MuJoCo's
soft contacts let the ball press into a wall (SOFT_CONTACT): the ball's centre can go where no grown wall is, so
the oracle judges the centre's path, as it judges the point agent's path on the other domains. The horizon R is the largest distance the ball covers in k_max steps in
the training data.

Dev and test pairs are drawn as on the other domains: starts and goals from random walks of N(0, 0.05²) steps in
the free space (`cigan.evaluation.pairs`), judged by the same oracle.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from cigan.domains.base import PlanarDomain, Wall
from cigan.domains.maze import grid_walls
from cigan.errors import CiganError

MAZES = {"umaze": ("U_MAZE", "PointMaze_UMaze-v3"), "medium": ("MEDIUM_MAZE", "PointMaze_Medium-v3"),
         "large": ("LARGE_MAZE", "PointMaze_Large-v3")}
"""Our name → (the map in gymnasium_robotics.envs.maze.maps, the Gymnasium id that rolls it out)."""
CELL = 1.0
"""Gymnasium-Robotics' default maze_size_scaling (metres per cell), with which the data is collected."""
BALL_RADIUS = 0.1
"""The ball's sphere (point.xml, geom "particle_geom"); tests/test_pointmaze.py checks it against MuJoCo's model."""
SOFT_CONTACT = 0.05
"""How far the ball's centre gets inside its radius from a wall: MuJoCo's contacts are soft, and under the
collector's held actions the ball presses into the wall it rolls against (UMaze data: the centre 0.055 m from a
wall at the closest, 1% of the observations under 0.084 m, 10% at 0.100–0.103 m, in contact). Walls are grown by
BALL_RADIUS - SOFT_CONTACT, so that every training observation is a free state of the oracle
(tests/test_pointmaze.py checks it); grown by the full radius, 8% of them would lie inside a wall."""
K_RANGE = (10, 20)
"""Training pairs (o_t, o_{t+k}): the ball moves 0.023 m a step on average under the collector's actions (at most
0.073 m), so a pair spans a quarter to a half of a cell (UMaze data: median 0.12 network units; tunnels' pairs,
k of 5 to 9 steps of N(0, 0.05²), are of the same order)."""


def maze_grid(maze: str) -> np.ndarray:
    """The map of `maze` as a bool array (rows, cols), True = wall."""
    from gymnasium_robotics.envs.maze import maps

    return np.array(getattr(maps, MAZES[maze][0]), dtype=object) == 1


def grown_walls(grid: np.ndarray, radius_m: float) -> tuple[list[Wall], float]:
    """The wall cells as rectangles in network units, grown by `radius_m` metres, plus wall strips outside a
    non-square map; and HALF, the metres per network unit."""
    rows, cols = grid.shape
    half = max(rows, cols) * CELL / 2
    sx, sy, grow = cols * CELL / 2 / half, rows * CELL / 2 / half, radius_m / half
    walls = [Wall(w.name, w.xmin * sx - grow, w.xmax * sx + grow, w.ymin * sy - grow, w.ymax * sy + grow)
             for w in grid_walls(grid, "maze map", limit=None)]
    if sy < 1:
        walls += [Wall("outside the map (top)", -1.0, 1.0, sy, 1.0), Wall("outside the map (bottom)", -1.0, 1.0, -1.0, -sy)]
    if sx < 1:
        walls += [Wall("outside the map (left)", -1.0, -sx, -1.0, 1.0), Wall("outside the map (right)", sx, 1.0, -1.0, 1.0)]
    return walls, half


@dataclass(eq=False)
class PointMazeDomain(PlanarDomain):
    """A PointMaze map with its MuJoCo training data (see the module doc)."""

    maze: str = "umaze"
    half: float = 1.0
    """Metres per network unit (half the longer side of the map)."""
    dataset_id: str = ""
    hold: int = 10
    """Collector: each random action is held this many steps."""
    collect_seed: int = 0

    @cached_property
    def _episodes(self) -> tuple[np.ndarray, np.ndarray]:
        """The training rows (R, T, 2) in network units and their lengths, collected first if not in the store."""
        from cigan.domains.pointmaze_data import ensure_dataset
        from cigan.sources.domain import as_walks
        from cigan.sources.minari_store import load_minari

        ensure_dataset(self)
        episodes = load_minari(self.dataset_id, "observation", (0, 1))
        walks, lengths = as_walks(episodes, np.arange(len(episodes.lengths)))
        return walks / self.half, lengths

    def training_walks(self, seed: int) -> tuple[np.ndarray, np.ndarray | None]:
        return self._episodes

    @cached_property
    def horizon(self) -> float:
        from cigan.sources.domain import walk_horizon

        return walk_horizon(*self._episodes, self.k_range[1])


def pointmaze(maze: str) -> PointMazeDomain:
    """`pointmaze:NAME` with NAME one of umaze, medium, large (any case)."""
    key = maze.lower()
    if key not in MAZES:
        raise CiganError(f"unknown PointMaze map {maze!r}, expected one of {', '.join(MAZES)}")
    try:
        grid = maze_grid(key)
    except ImportError:
        raise CiganError('pointmaze:... needs Gymnasium-Robotics and MuJoCo: pip install -e ".[gym]"') from None
    walls, half = grown_walls(grid, BALL_RADIUS - SOFT_CONTACT)
    from cigan.domains.pointmaze_data import DEFAULT_EPISODES, DEFAULT_STEPS

    return PointMazeDomain(
        name=f"pointmaze:{key}", walls=walls, step_std=0.05, k_range=K_RANGE, n_trajectories=DEFAULT_EPISODES,
        trajectory_length=DEFAULT_STEPS, maze=key, half=half, dataset_id=f"cigan/pointmaze-{key}-v0",
        description=f"PointMaze {key} ({grid.shape[0]}×{grid.shape[1]} cells of {CELL:g} m) on MuJoCo; walls grown "
                    f"by the ball's radius {BALL_RADIUS} m less {SOFT_CONTACT} m of soft contact")
