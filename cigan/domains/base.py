"""One interface for every 2D navigation domain: geometry, random-walk data, and the exact oracle.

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

from cigan.domains.geodesic import VisibilityGraph
from cigan.errors import CiganError
from cigan.geometry import in_box, points_in_discs, points_in_rects, segments_hit_discs, segments_hit_rects

MAX_START_TRIES = 1000
"""Uniform candidates drawn per start position before `sample_starts` gives up (free space under 1/1000 of the map)."""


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
class Verdict:
    """The oracle's answer for one start/goal pair and one plan (None = "no plan")."""

    feasible: bool
    reason: str
    length: float = float("nan")  # Euclidean length of the plan's polyline (nan for "no plan")
    measured: bool = True
    """False where there is no oracle (recorded data, `cigan.sources.domain`): `feasible` means nothing then."""


@dataclass
class PlanarDomain:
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
    def _step_allowed(self, p0: np.ndarray, p1: np.ndarray, key: np.ndarray) -> np.ndarray:
        ok = in_box(p1) & ~segments_hit_rects(p0, p1, self.wall_rects).any(axis=1)
        if self.door is not None:
            ok &= key | ~segments_hit_rects(p0, p1, np.array([self.door.rect]))[:, 0]
        return ok

    def _picks_key(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        k = self.key
        return segments_hit_discs(p0, p1, np.array([[k.x, k.y]]), np.array([k.radius]))[:, 0]

    def sample_starts(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Uniform free positions (key not held), with a share `start_region_fraction` inside the start regions."""
        def free_uniform(lo: np.ndarray, hi: np.ndarray, count: int) -> np.ndarray:
            """Rejection sampling of free positions (without the key) in boxes lo..hi, in batches, with at most
            MAX_START_TRIES candidates per position (free space under 0.1% of the boxes is an error, not a hang)."""
            got, drawn, budget = np.zeros((0, 2)), 0, MAX_START_TRIES * count + 10_000
            while len(got) < count:
                if drawn >= budget:
                    raise CiganError(f"domain {self.name!r}: only {len(got)} of {count} uniform start positions "
                                     f"were free after {drawn:,} tries (free space about {len(got) / drawn:.2g} "
                                     f"of the map), expected at least 1/{MAX_START_TRIES} free")
                idx = rng.integers(len(lo), size=2 * (count - len(got)) + 16)
                drawn += len(idx)
                cand = rng.uniform(lo[idx], hi[idx])
                if self.key is not None:
                    cand = np.concatenate([cand, np.zeros((len(cand), 1))], axis=1)
                got = np.concatenate([got, cand[self.is_free(cand)][:, :2][: count - len(got)]], axis=0)
            return got

        n_region = int(round(self.start_region_fraction * n)) if self.start_regions else 0
        rects = np.array([w.rect for w in self.start_regions]).reshape(-1, 4)
        in_regions = free_uniform(rects[:, [0, 2]], rects[:, [1, 3]], n_region) if n_region else np.zeros((0, 2))
        anywhere = free_uniform(np.array([[-1.0, -1.0]]), np.array([[1.0, 1.0]]), n - n_region)
        out = np.concatenate([in_regions, anywhere], axis=0)
        return out

    def sample_trajectories(self, n: int | None = None, length: int | None = None, *, seed: int) -> np.ndarray:
        """Random walks (n, length, obs_dim), float64, reproducible from `seed`.

        Each step is N(0, step_std²·I); a step that is not allowed (leaves the map, touches a wall, or the door
        without the key) is resampled up to `max_tries` times, and then the walker stays. The loop runs over
        time steps; every trajectory advances at once.
        """
        n = self.n_trajectories if n is None else n
        length = self.trajectory_length if length is None else length
        rng = np.random.default_rng(seed)
        pos = self.sample_starts(n, rng)
        key = np.zeros(n, dtype=bool)
        out = np.zeros((n, length, self.obs_dim))
        out[:, 0, :2] = pos
        for t in range(1, length):
            new = pos.copy()
            todo = np.arange(n)
            for _ in range(self.max_tries):
                prop = pos[todo] + rng.normal(0.0, self.step_std, size=(len(todo), 2))
                ok = self._step_allowed(pos[todo], prop, key[todo])
                new[todo[ok]] = prop[ok]
                todo = todo[~ok]
                if len(todo) == 0:
                    break
            if self.key is not None:
                key |= self._picks_key(pos, new)
            pos = new
            out[:, t, :2] = pos
            if self.key is not None:
                out[:, t, 2] = key * self.key_scale
        return out

    def training_walks(self, seed: int) -> tuple[np.ndarray, np.ndarray | None]:
        """The walks (N, T, obs_dim) a method trains on for `seed`, and their lengths (None: all T long)."""
        return self.sample_trajectories(seed=seed), None

    def training_pairs(self, trajectories: np.ndarray, *, seed: int, lengths: np.ndarray | None = None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pairs (o_t, o_{t+k}), k ~ U{k_range}, one per (trajectory, t) with t + k inside the trajectory (inside
        its first `lengths[i]` steps when given: padded steps of recorded episodes are never used).

        Returns (o, o_next, index) where index (P, 3) holds (trajectory, t, t + k).
        """
        n, length, _ = trajectories.shape
        rng = np.random.default_rng(seed)
        k = rng.integers(self.k_range[0], self.k_range[1] + 1, size=(n, length))
        tt = np.broadcast_to(np.arange(length), (n, length))
        ii = np.broadcast_to(np.arange(n)[:, None], (n, length))
        keep = tt + k < (length if lengths is None else np.asarray(lengths)[:, None])
        i, t, kk = ii[keep], tt[keep], k[keep]
        return trajectories[i, t], trajectories[i, t + kk], np.stack([i, t, t + kk], axis=1)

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

    # ------------------------------------------------------------------ ground truth
    @cached_property
    def _world_without_key(self) -> VisibilityGraph:
        rects = self.wall_rects if self.door is None else np.concatenate([self.wall_rects, [self.door.rect]])
        discs = None if self.key is None else np.array([[self.key.x, self.key.y, self.key.radius]])
        return VisibilityGraph(rects, discs)

    @cached_property
    def _world_with_key(self) -> VisibilityGraph:
        return VisibilityGraph(self.wall_rects)

    def shortest_length(self, starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """Exact geodesic distance from each start to its goal (inf where unreachable).

        Without the key the door and the key disc are obstacles (entering the disc picks the key up); with it
        neither is. From "no key" to "key" the path touches the disc first: we minimise over 128 points on the
        disc's rim (error ≤ 2πr/128 ≈ 0.01 for r = 0.2). From "key" to "no key" there is no path.
        """
        starts = np.asarray(starts, dtype=np.float64).reshape(-1, self.obs_dim)
        goals = np.asarray(goals, dtype=np.float64).reshape(-1, self.obs_dim)
        if self.key is None:
            return self._world_without_key.distance(starts, goals)
        ks, kg = self.has_key(starts), self.has_key(goals)
        out = np.full(len(starts), np.inf)
        same0, same1, pick = ~ks & ~kg, ks & kg, ~ks & kg
        out[same0] = self._world_without_key.distance(starts[same0, :2], goals[same0, :2])
        out[same1] = self._world_with_key.distance(starts[same1, :2], goals[same1, :2])
        if pick.any():
            a = 2 * np.pi * np.arange(128) / 128
            rim = np.stack([self.key.x + np.cos(a) * self.key.radius * (1 + 1e-4),
                            self.key.y + np.sin(a) * self.key.radius * (1 + 1e-4)], axis=1)
            rim = rim[self._world_with_key.is_free(rim)]
            to_rim = self._world_without_key.distance_matrix(starts[pick, :2], rim)  # (P, X)
            from_rim = self._world_with_key.distance_matrix(rim, goals[pick, :2])  # (X, P)
            out[pick] = (to_rim + from_rim.T).min(axis=1)
        return out

    def reachable(self, starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
        return np.isfinite(self.shortest_length(starts, goals))

    # ------------------------------------------------------------------ oracle
    def check_plans(self, starts: np.ndarray, goals: np.ndarray, plans: list[np.ndarray | None],
                    *, reachable: np.ndarray | None = None) -> list[Verdict]:
        """The exact oracle, vectorised over every segment of every plan.

        A plan (m, obs_dim) is feasible when it starts at the start and ends at the goal, every waypoint is on
        the map, no segment touches a wall, the door is crossed only with the key held at the segment's start,
        the key is never dropped, it turns on only on a segment that touches the key disc (and a segment without
        the key never touches the disc), and no hop is longer than the horizon R. "No plan" (None) is correct
        exactly when the goal is unreachable.
        """
        starts = np.asarray(starts, dtype=np.float64).reshape(-1, self.obs_dim)
        goals = np.asarray(goals, dtype=np.float64).reshape(-1, self.obs_dim)
        if reachable is None:
            reachable = self.reachable(starts, goals)
        verdicts: list[Verdict | None] = [None] * len(plans)
        seg_plan, seg_idx, a_list, b_list = [], [], [], []
        for i, plan in enumerate(plans):
            if plan is None:
                verdicts[i] = Verdict(not reachable[i], "no plan: correct, the goal is unreachable" if not reachable[i]
                                      else "no plan: wrong, the goal is reachable")
                continue
            plan = np.asarray(plan, dtype=np.float64)
            if plan.ndim != 2 or plan.shape[1] != self.obs_dim or len(plan) < 1:
                verdicts[i] = Verdict(False, f"plan has shape {plan.shape}, expected (m, {self.obs_dim})")
                continue
            if not np.all(np.isfinite(plan)):
                verdicts[i] = Verdict(False, "plan has non-finite waypoints")
                continue
            if not np.allclose(plan[0, :2], starts[i, :2], atol=1e-6) or self.has_key(plan[0]) != self.has_key(starts[i]):
                verdicts[i] = Verdict(False, "plan does not begin at the start")
                continue
            if not np.allclose(plan[-1, :2], goals[i, :2], atol=1e-6) or self.has_key(plan[-1]) != self.has_key(goals[i]):
                verdicts[i] = Verdict(False, "plan does not end at the goal")
                continue
            if len(plan) == 1:
                plan = np.concatenate([plan, plan])
            seg_plan.append(np.full(len(plan) - 1, i))
            seg_idx.append(np.arange(len(plan) - 1))
            a_list.append(plan[:-1])
            b_list.append(plan[1:])
        if seg_plan:
            self._check_segments(np.concatenate(seg_plan), np.concatenate(seg_idx), np.concatenate(a_list),
                                 np.concatenate(b_list), plans, verdicts)
        return verdicts  # type: ignore[return-value]

    def _check_segments(self, plan_of: np.ndarray, index: np.ndarray, a: np.ndarray, b: np.ndarray,
                        plans: list, verdicts: list) -> None:
        problems: list[tuple[np.ndarray, callable]] = []
        off_a, off_b = ~in_box(a), ~in_box(b)

        def off_map(s: int) -> str:
            w, p = (index[s], a[s]) if off_a[s] else (index[s] + 1, b[s])
            return f"waypoint {w} ({p[0]:.3f}, {p[1]:.3f}) is off the map"

        problems.append((off_a | off_b, off_map))
        hits = segments_hit_rects(a, b, self.wall_rects) if len(self.walls) else np.zeros((len(a), 0), bool)
        problems.append((hits.any(axis=1), lambda s: f"segment {index[s]} ({a[s, 0]:.3f}, {a[s, 1]:.3f}) → "
                         f"({b[s, 0]:.3f}, {b[s, 1]:.3f}) crosses wall '{self.walls[int(np.argmax(hits[s]))].name}'"))
        if self.key is not None:
            ka, kb = self.has_key(a), self.has_key(b)
            door = segments_hit_rects(a, b, np.array([self.door.rect]))[:, 0]
            touches = self._picks_key(a, b)
            problems.append((ka & ~kb, lambda s: f"the key is dropped at waypoint {index[s] + 1}"))
            problems.append((door & ~ka, lambda s: f"segment {index[s]} crosses the door without the key"))
            problems.append((~ka & kb & ~touches, lambda s: f"the key turns on at waypoint {index[s] + 1}, "
                             "on a segment that never touches the key region"))
            problems.append((~ka & ~kb & touches, lambda s: f"segment {index[s]} passes through the key region "
                             "without picking up the key"))
        hop = np.linalg.norm(b[:, :2] - a[:, :2], axis=1)
        problems.append((hop > self.horizon, lambda s: f"hop {index[s]} is {hop[s]:.3f} long, beyond the horizon "
                         f"R = {self.horizon:.3f}"))
        bad = np.zeros(len(a), dtype=bool)
        reason = np.full(len(a), -1)
        for j, (mask, _) in enumerate(problems):
            reason[mask & ~bad] = j
            bad |= mask
        length = np.bincount(plan_of, weights=hop, minlength=len(plans))
        feasible_plans = np.unique(plan_of)
        bad_plans, first = np.unique(plan_of[bad], return_index=True)  # the first bad segment gives the reason
        first_bad = dict(zip(bad_plans.tolist(), np.flatnonzero(bad)[first].tolist()))
        for i in feasible_plans.tolist():
            s = first_bad.get(i)
            verdicts[i] = Verdict(True, "feasible", float(length[i])) if s is None else \
                Verdict(False, problems[reason[s]][1](s), float(length[i]))
