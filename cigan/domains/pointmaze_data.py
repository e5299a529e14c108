"""The PointMaze training data: MuJoCo roll-outs saved by Minari's own DataCollector into the local Minari store.

Each episode starts where Gymnasium-Robotics' `reset` puts the ball (a random free cell, plus noise) and runs
DEFAULT_STEPS steps of actions drawn uniformly from [-1, 1]² and each held for `hold` steps, so that the ball
travels along corridors instead of jittering in place (`continuing_task`: reaching the goal ends nothing). The
store is $MINARI_DATASETS_PATH, else Minari's default. Collect the default dataset of a maze ahead of its first use:

    python -m cigan.domains.pointmaze_data umaze

Measured: DEFAULT_EPISODES × DEFAULT_STEPS = 24,000 steps in about 80 s on 2 shared CPU cores (the collector's
per-step bookkeeping costs more than MuJoCo's step).
"""

from __future__ import annotations

import shutil
import sys
import time
import warnings

import numpy as np
import tyro

from cigan.errors import CiganError

DEFAULT_EPISODES = 120
DEFAULT_STEPS = 200
INSTALL = 'pip install -e ".[gym]"'


def collect(domain, *, episodes: int = DEFAULT_EPISODES, steps: int = DEFAULT_STEPS, progress: bool = True) -> float:
    """Roll out `domain`'s maze and save `domain.dataset_id` in the store; returns the seconds it took. A failed
    or interrupted collection leaves no dataset behind (the next use collects again)."""
    try:
        import gymnasium as gym
        import gymnasium_robotics
        import minari
    except ImportError as e:
        raise CiganError(f"collecting PointMaze data needs {e.name}: {INSTALL}") from None
    from cigan.domains.pointmaze import CELL, MAZES

    gym.register_envs(gymnasium_robotics)
    t0 = time.perf_counter()
    env = minari.DataCollector(gym.make(MAZES[domain.maze][1], max_episode_steps=steps, continuing_task=True))
    if env.unwrapped.maze.maze_size_scaling != CELL:  # the oracle's geometry assumes Gymnasium-Robotics' default
        raise CiganError(f"{MAZES[domain.maze][1]} has cells of {env.unwrapped.maze.maze_size_scaling} m, "
                         f"expected {CELL}")
    rng = np.random.default_rng(domain.collect_seed)
    try:
        for ep in range(episodes):
            env.reset(seed=domain.collect_seed + ep)
            for t in range(steps):
                if t % domain.hold == 0:
                    action = rng.uniform(-1.0, 1.0, size=2).astype(np.float32)
                _, _, terminated, truncated, _ = env.step(action)
                if terminated or truncated:
                    break
            if progress and (ep + 1) % 20 == 0:
                print(f"  {ep + 1}/{episodes} episodes ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Minari's advice to name an e-mail address and an evaluation env
            env.create_dataset(domain.dataset_id, algorithm_name=f"uniform random actions held {domain.hold} steps",
                               author="cigan", code_permalink="cigan/domains/pointmaze_data.py",
                               description=f"PointMaze {domain.maze}: {episodes} episodes of {steps} steps from "
                                           f"random resets, seed {domain.collect_seed} (cigan)")
    except BaseException:
        _remove(domain.dataset_id)
        raise
    finally:
        env.close()
    return time.perf_counter() - t0


def _remove(dataset_id: str) -> None:
    from minari.storage.datasets_root_dir import get_dataset_path

    shutil.rmtree(get_dataset_path(dataset_id), ignore_errors=True)


def ensure_dataset(domain) -> None:
    """Collect `domain`'s default dataset if the store does not hold it yet."""
    try:
        import minari
    except ImportError:
        raise CiganError(f"pointmaze:... needs the minari package: {INSTALL}") from None
    if domain.dataset_id in minari.list_local_datasets():
        return
    print(f"collecting the PointMaze {domain.maze} dataset {domain.dataset_id!r} ({DEFAULT_EPISODES} episodes × "
          f"{DEFAULT_STEPS} steps) into the Minari store; once only", file=sys.stderr)
    seconds = collect(domain)
    print(f"collected {domain.dataset_id!r} in {seconds:.0f} s", file=sys.stderr)


def main(maze: tyro.conf.Positional[str] = "umaze") -> None:
    """Collect the default dataset of `maze` (umaze, medium, large), unless the store holds it already."""
    from cigan.domains.pointmaze import pointmaze

    ensure_dataset(pointmaze(maze))


if __name__ == "__main__":
    tyro.cli(main)
