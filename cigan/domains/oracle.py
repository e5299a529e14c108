"""The exact oracle of a generated domain: the ground truth (geodesic distances, reachability) and the verdict on
each plan, judged by the same dynamics the training walks follow (`PlanarDomain.step_allowed`, `picks_key`)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from cigan.domains.geodesic import VisibilityGraph
from cigan.geometry import in_box, segments_hit_rects

if TYPE_CHECKING:
    from cigan.domains.base import PlanarDomain


@dataclass
class Verdict:
    """The oracle's answer for one start/goal pair and one plan (None = "no plan")."""

    feasible: bool
    reason: str
    length: float = float("nan")  # Euclidean length of the plan's polyline (nan for "no plan")
    measured: bool = True
    """False where there is no oracle (recorded data, `cigan.sources.domain`): `feasible` means nothing then."""


class Oracle:
    """Ground truth and plan checks for one domain; its visibility graphs are built on first use and kept."""

    def __init__(self, domain: PlanarDomain) -> None:
        self.domain = domain

    @cached_property
    def world_without_key(self) -> VisibilityGraph:
        d = self.domain
        rects = d.wall_rects if d.door is None else np.concatenate([d.wall_rects, [d.door.rect]])
        discs = None if d.key is None else np.array([[d.key.x, d.key.y, d.key.radius]])
        return VisibilityGraph(rects, discs)

    @cached_property
    def world_with_key(self) -> VisibilityGraph:
        return VisibilityGraph(self.domain.wall_rects)

    def shortest_length(self, starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """Exact geodesic distance from each start to its goal (inf where unreachable).

        Without the key the door and the key disc are obstacles (entering the disc picks the key up); with it
        neither is. From "no key" to "key" the path touches the disc first: we minimise over 128 points on the
        disc's rim (error ≤ 2πr/128 ≈ 0.01 for r = 0.2). From "key" to "no key" there is no path.
        """
        d = self.domain
        starts = np.asarray(starts, dtype=np.float64).reshape(-1, d.obs_dim)
        goals = np.asarray(goals, dtype=np.float64).reshape(-1, d.obs_dim)
        if d.key is None:
            return self.world_without_key.distance(starts, goals)
        ks, kg = d.has_key(starts), d.has_key(goals)
        out = np.full(len(starts), np.inf)
        same0, same1, pick = ~ks & ~kg, ks & kg, ~ks & kg
        out[same0] = self.world_without_key.distance(starts[same0, :2], goals[same0, :2])
        out[same1] = self.world_with_key.distance(starts[same1, :2], goals[same1, :2])
        if pick.any():
            a = 2 * np.pi * np.arange(128) / 128
            rim = np.stack([d.key.x + np.cos(a) * d.key.radius * (1 + 1e-4),
                            d.key.y + np.sin(a) * d.key.radius * (1 + 1e-4)], axis=1)
            rim = rim[self.world_with_key.is_free(rim)]
            to_rim = self.world_without_key.distance_matrix(starts[pick, :2], rim)  # (P, X)
            from_rim = self.world_with_key.distance_matrix(rim, goals[pick, :2])  # (X, P)
            out[pick] = (to_rim + from_rim.T).min(axis=1)
        return out

    def check_plans(self, starts: np.ndarray, goals: np.ndarray, plans: list[np.ndarray | None],
                    *, reachable: np.ndarray | None = None) -> list[Verdict]:
        """The exact oracle, vectorised over every segment of every plan.

        A plan (m, obs_dim) is feasible when it starts at the start and ends at the goal, every waypoint is on
        the map, no segment touches a wall, the door is crossed only with the key held at the segment's start,
        the key is never dropped, it turns on only on a segment that touches the key disc (and a segment without
        the key never touches the disc), and no hop is longer than the horizon R. "No plan" (None) is correct
        exactly when the goal is unreachable.
        """
        d = self.domain
        starts = np.asarray(starts, dtype=np.float64).reshape(-1, d.obs_dim)
        goals = np.asarray(goals, dtype=np.float64).reshape(-1, d.obs_dim)
        if reachable is None:
            reachable = d.reachable(starts, goals)
        verdicts: list[Verdict | None] = [None] * len(plans)
        seg_plan, seg_idx, a_list, b_list = [], [], [], []
        for i, plan in enumerate(plans):
            if plan is None:
                verdicts[i] = Verdict(not reachable[i], "no plan: correct, the goal is unreachable" if not reachable[i]
                                      else "no plan: wrong, the goal is reachable")
                continue
            plan = np.asarray(plan, dtype=np.float64)
            if plan.ndim != 2 or plan.shape[1] != d.obs_dim or len(plan) < 1:
                verdicts[i] = Verdict(False, f"plan has shape {plan.shape}, expected (m, {d.obs_dim})")
                continue
            if not np.all(np.isfinite(plan)):
                verdicts[i] = Verdict(False, "plan has non-finite waypoints")
                continue
            if not np.allclose(plan[0, :2], starts[i, :2], atol=1e-6) or d.has_key(plan[0]) != d.has_key(starts[i]):
                verdicts[i] = Verdict(False, "plan does not begin at the start")
                continue
            if not np.allclose(plan[-1, :2], goals[i, :2], atol=1e-6) or d.has_key(plan[-1]) != d.has_key(goals[i]):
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
        """Verdicts of the plans that reached the segment checks; the first bad segment of a plan gives its reason."""
        d = self.domain
        problems: list[tuple[np.ndarray, callable]] = []
        off_a, off_b = ~in_box(a), ~in_box(b)

        def off_map(s: int) -> str:
            w, p = (index[s], a[s]) if off_a[s] else (index[s] + 1, b[s])
            return f"waypoint {w} ({p[0]:.3f}, {p[1]:.3f}) is off the map"

        problems.append((off_a | off_b, off_map))
        hits = segments_hit_rects(a, b, d.wall_rects) if len(d.walls) else np.zeros((len(a), 0), bool)
        problems.append((hits.any(axis=1), lambda s: f"segment {index[s]} ({a[s, 0]:.3f}, {a[s, 1]:.3f}) → "
                         f"({b[s, 0]:.3f}, {b[s, 1]:.3f}) crosses wall '{d.walls[int(np.argmax(hits[s]))].name}'"))
        if d.key is not None:
            ka, kb = d.has_key(a), d.has_key(b)
            door = segments_hit_rects(a, b, np.array([d.door.rect]))[:, 0]
            touches = d.picks_key(a, b)
            problems.append((ka & ~kb, lambda s: f"the key is dropped at waypoint {index[s] + 1}"))
            problems.append((door & ~ka, lambda s: f"segment {index[s]} crosses the door without the key"))
            problems.append((~ka & kb & ~touches, lambda s: f"the key turns on at waypoint {index[s] + 1}, "
                             "on a segment that never touches the key region"))
            problems.append((~ka & ~kb & touches, lambda s: f"segment {index[s]} passes through the key region "
                             "without picking up the key"))
        hop = np.linalg.norm(b[:, :2] - a[:, :2], axis=1)
        problems.append((hop > d.horizon, lambda s: f"hop {index[s]} is {hop[s]:.3f} long, beyond the horizon "
                         f"R = {d.horizon:.3f}"))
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
