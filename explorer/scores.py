"""Each method's score from the evaluation harness: `feasibility_mean` of the benchmark results JSON files
(`benchmarks/results/*.json`, written by `cigan evaluate --out`), keyed by the domain and method named inside
each file (not by the file name, whose `maze:` becomes `maze-`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"


@dataclass(frozen=True)
class Score:
    feasibility_mean: float
    feasibility_std: float | None
    n_seeds: int
    selected: dict
    """The hyper-parameters chosen on dev (e.g. {"n_clusters": 256})."""

    def text(self) -> str:
        std = "" if self.feasibility_std is None else f" ± {100 * self.feasibility_std:.1f}"
        chosen = ", ".join(f"{k}={v}" for k, v in self.selected.items())
        return (f"{100 * self.feasibility_mean:.1f}%{std} feasible (test, {self.n_seeds} seed(s)"
                + (f", {chosen})" if chosen else ")"))


def load_scores(results_dir: Path = RESULTS) -> dict[tuple[str, str], Score]:
    """{(domain name, method): Score} for every readable results file; unreadable files are skipped."""
    out: dict[tuple[str, str], Score] = {}
    if not results_dir.is_dir():
        return out
    for path in sorted(results_dir.glob("*.json")):
        try:
            r = json.loads(path.read_text())
            out[(str(r["domain"]), str(r["method"]))] = Score(
                float(r["feasibility_mean"]), None if r.get("feasibility_std") is None else float(r["feasibility_std"]),
                int(r.get("n_seeds", 1)), dict(r.get("selected") or {}))
        except (OSError, ValueError, KeyError, TypeError):
            continue
    return out
