"""One interface for every 2D navigation domain (`PlanarDomain`): its description and geometry; it generates its
data with `cigan.domains.walks` and judges plans with `cigan.domains.oracle`.

A domain is the square map [-1, 1]² minus closed axis-aligned wall rectangles, optionally with a door (a wall
that is passable only while holding the key) and a key region (a disc where the key is picked up). Observations
are (x, y) or, with a key, (x, y, key) with key ∈ {0, key_scale}. Tunnels, door-key, rescaled door-key and user
mazes are all instances of `PlanarDomain`; they differ only in numbers (see each module).

Dynamics (shared by the data and the oracle, so the oracle judges exactly what the data can do):
- a step is a straight segment; it is allowed when both ends are on the map and it touches no wall, and the
  door only if the key is held at the start of the step;
- the key is picked up by any step whose segment touches the key disc, and is never dropped.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import ClassVar

import numpy as np

from cigan.domains import walks
from cigan.domains.oracle import Oracle, Verdict
from cigan.errors import CiganError
from cigan.geometry import in_box, points_in_discs, points_in_rects, segments_hit_discs, segments_hit_rects


@dataclass(frozen=True)
class Wall:
    """A closed axis-aligned rectangle. Names appear in the oracle's reasons ("crosses wall 'meridian'")."""

    name: str
    xmin: float
    xmax: float
    ymin: float
    ymax: float

    @property
    def rect(self) -> tuple[float, float, float, float]:
        return (self.xmin, self.xmax, self.ymin, self.ymax)


@dataclass(frozen=True)
class KeyRegion:
    """The disc in which the key is picked up."""

    x: float
    y: float
    radius: float


@dataclass
class PlanarDomain:
    """A domain's numbers (walls, door, key, walk parameters) and the geometry and dynamics they define."""

    has_oracle: ClassVar[bool] = True
    """False for recorded data without known geometry (`cigan.sources.domain.TrajectoryDomain`)."""
    name: str
    walls: list[Wall]
    step_std: float
    """Standard deviation of each random-walk step, per axis (the paper's "length scale")."""
    k_range: tuple[int, int]
    """Training pairs are (o_t, o_{t+k}) with k ~ U{k_range[0]..k_range[1]}."""
    n_trajectories: int = 1000
    trajectory_length: int = 100
    door: Wall | None = None
    key: KeyRegion | None = None
    key_scale: float = 1.0
    """The key flag's value when held: 1 for door-key, ε = 0.1 for rescaled door-key."""
    start_regions: list[Wall] = field(default_factory=list)
    """Rectangles where a share `start_region_fraction` of the walks start (e.g. the tunnels, to cover the chokes)."""
    start_region_fraction: float = 0.0
    max_tries: int = 20
    """A step that hits a wall is resampled up to this many times; then the walker stays put."""
    description: str = field(default="", metadata={"fingerprint": False})
    """In words, for people; it changes no data (so the explorer's fit cache ignores it)."""

    # ------------------------------------------------------------------ geometry
    @property
    def obs_dim(self) -> int:
        return 3 if self.key is not None else 2

    @cached_property
    def wall_rects(self) -> np.ndarray:
        return np.array([w.rect for w in self.walls], dtype=np.float64).reshape(-1, 4)

    def is_free(self, obs: np.ndarray) -> np.ndarray:
        """Where an observation is a state the agent can be in (on the map, not in a wall, key consistent)."""
        obs = np.asarray(obs, dtype=np.float64).reshape(-1, self.obs_dim)
        free = in_box(obs) & ~points_in_rects(obs, self.wall_rects).any(axis=1)
        if self.key is not None:
            held = self.has_key(obs)
            free &= held | ~points_in_rects(obs, np.array([self.door.rect])).any(axis=1)
            free &= held | ~self._in_key_region(obs)
        return free

    def has_key(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        if self.key is None:
            return np.zeros(obs.shape[:-1], dtype=bool)
        return obs[..., 2] > self.key_scale / 2

    def _in_key_region(self, obs: np.ndarray) -> np.ndarray:
        return points_in_discs(obs, np.array([[self.key.x, self.key.y]]), np.array([self.key.radius]))[:, 0]

    def check_observation(self, obs: np.ndarray, what: str = "observation") -> np.ndarray:
        """Validate one user-given observation; raise CiganError naming the problem."""
        obs = np.asarray(obs, dtype=np.float64).reshape(-1)
        if obs.shape[0] != self.obs_dim:
            fields = "x,y,key" if self.key is not None else "x,y"
            raise CiganError(f"{what} has {obs.shape[0]} values, expected {self.obs_dim} ({fields}) for domain "
                             f"'{self.name}'")
        if not np.all(np.isfinite(obs)):
            raise CiganError(f"{what} {obs.tolist()} is not finite")
        if not in_box(obs):
            raise CiganError(f"{what} ({obs[0]:g}, {obs[1]:g}) is outside the map [-1, 1]²")
        hit = points_in_rects(obs[None], self.wall_rects)[0]
        if hit.any():
            raise CiganError(f"{what} ({obs[0]:g}, {obs[1]:g}) is inside wall '{self.walls[int(np.argmax(hit))].name}'")
        if self.key is not None:
            if not np.isclose(obs[2], 0.0) and not np.isclose(obs[2], self.key_scale):
                raise CiganError(f"{what} key flag is {obs[2]:g}, expected 0 or {self.key_scale:g}")
            if not self.is_free(obs[None])[0]:
                where = "the door" if points_in_rects(obs[None], np.array([self.door.rect]))[0, 0] else "the key region"
                raise CiganError(f"{what} ({obs[0]:g}, {obs[1]:g}) without the key is inside {where}, which no "
                                 "state without the key can be")
        return obs

    # ------------------------------------------------------------------ dynamics
    def step_allowed(self, p0: np.ndarray, p1: np.ndarray, key: np.ndarray) -> np.ndarray:
        """Where a straight step p0 → p1 may be taken: it ends on the map, touches no wall, and touches the door
        only with the key held (`key`, at the step's start)."""
        ok = in_box(p1) & ~segments_hit_rects(p0, p1, self.wall_rects).any(axis=1)
        if self.door is not None:
            ok &= key | ~segments_hit_rects(p0, p1, np.array([self.door.rect]))[:, 0]
        return ok

    def picks_key(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        """Where a step p0 → p1 touches the key disc (and so picks the key up)."""
        k = self.key
        return segments_hit_discs(p0, p1, np.array([[k.x, k.y]]), np.array([k.radius]))[:, 0]

    # ------------------------------------------------------------------ data (cigan.domains.walks)
    def sample_starts(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Uniform free positions (key not held), with a share `start_region_fraction` inside the start regions."""
        return walks.sample_starts(self, n, rng)

    def sample_trajectories(self, n: int | None = None, length: int | None = None, *, seed: int) -> np.ndarray:
        """Random walks (n, length, obs_dim) reproducible from `seed`, n and length by default the domain's."""
        n = self.n_trajectories if n is None else n
        length = self.trajectory_length if length is None else length
        return walks.sample_trajectories(self, n, length, seed)

    def training_walks(self, seed: int) -> tuple[np.ndarray, np.ndarray | None]:
        """The walks (N, T, obs_dim) a method trains on for `seed`, and their lengths (None: all T long)."""
        return self.sample_trajectories(seed=seed), None

    def training_pairs(self, trajectories: np.ndarray, *, seed: int, lengths: np.ndarray | None = None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pairs (o_t, o_{t+k}), k ~ U{k_range}, and their index (trajectory, t, t + k) (`walks.draw_pairs`)."""
        return walks.draw_pairs(trajectories, self.k_range, seed=seed, lengths=lengths)

    def checkpoint_meta(self) -> dict:
        """What a checkpoint stores about its domain beyond the name (recorded data: its scaling)."""
        return {}

    def check_checkpoint_meta(self, meta: dict, where: str) -> None:
        """Refuse a checkpoint whose `checkpoint_meta` does not fit this domain (a generated domain: any)."""

    @cached_property
    def horizon(self) -> float:
        """R: the largest distance covered in k_max steps in the reference data (seed 0).

        Consecutive waypoints of a plan further apart than R cannot be one training pair apart, so the oracle
        rejects such hops. It is a property of the data's horizon, not of a method.
        """
        traj = self.sample_trajectories(seed=0)
        kmax = self.k_range[1]
        return float(np.linalg.norm(traj[:, kmax:, :2] - traj[:, :-kmax, :2], axis=-1).max())

    # ------------------------------------------------------------------ ground truth and oracle (cigan.domains.oracle)
    @cached_property
    def oracle(self) -> Oracle:
        """This domain's ground truth and plan checks (its visibility graphs are built on first use and kept)."""
        return Oracle(self)

    def shortest_length(self, starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """Exact geodesic distance from each start to its goal (inf where unreachable)."""
        return self.oracle.shortest_length(starts, goals)

    def reachable(self, starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
        return np.isfinite(self.shortest_length(starts, goals))

    def check_plans(self, starts: np.ndarray, goals: np.ndarray, plans: list[np.ndarray | None],
                    *, reachable: np.ndarray | None = None) -> list[Verdict]:
        """The exact oracle's verdict on each plan (None = "no plan"); see `Oracle.check_plans`."""
        return self.oracle.check_plans(starts, goals, plans, reachable=reachable)
