"""The paper's 2D domains and user mazes, behind one interface (`PlanarDomain`).

A domain is named by an entry of `DOMAINS` (a fixed domain: name → function making it) or of `FAMILIES` (a
family of domains: "PREFIX:ARGUMENT" → function of the argument). Adding one is an entry here and its own module
(docs/extending.md).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

from cigan.domains.base import KeyRegion, PlanarDomain, Wall
from cigan.domains.doorkey import door_key
from cigan.domains.maze import load_maze
from cigan.domains.oracle import Verdict
from cigan.domains.tunnels import tunnels
from cigan.errors import CiganError
from cigan.names import ASSETS_DIR

ASSETS = Path(__file__).resolve().parents[2] / ASSETS_DIR


def shipped_model(domain_name: str) -> Path:
    """Where a domain's shipped Causal InfoGAN checkpoint lies, shipped or not: assets/models/NAME-cigan with
    the family's ':' as '-' (maze:spiral → maze-spiral-cigan)."""
    return ASSETS / "models" / f"{domain_name.replace(':', '-')}-cigan"


def shipped_domains() -> tuple[str, ...]:
    """The domains with a shipped Causal InfoGAN, as benchmarks/ship_models.py recorded them
    (assets/models/shipped.json); () where nothing is shipped."""
    record = ASSETS / "models" / "shipped.json"
    return tuple(json.loads(record.read_text())) if record.is_file() else ()


def _maze(argument: str) -> PlanarDomain:
    """maze:PATH, or a shipped maze by its bare name (assets/mazes/NAME.txt)."""
    path, shipped = Path(argument), ASSETS / "mazes" / f"{argument}.txt"
    return load_maze(shipped if not path.exists() and shipped.exists() else path, f"maze:{argument}")


def _pointmaze(argument: str) -> PlanarDomain:
    from cigan.domains.pointmaze import pointmaze  # MuJoCo's data: imported only when asked for

    return pointmaze(argument)


DOMAINS: dict[str, Callable[[], PlanarDomain]] = {
    "tunnels": tunnels,
    "door-key": lambda: door_key(1.0),
    "rescaled-door-key": lambda: door_key(0.1),
}
"""The fixed domains (the paper's three), by name."""
FAMILIES: dict[str, Callable[[str], PlanarDomain]] = {"maze": _maze, "pointmaze": _pointmaze}
"""Families named "PREFIX:ARGUMENT": user and shipped mazes, D4RL's point mazes (umaze, medium, large)."""
PAPER_DOMAINS = tuple(DOMAINS)


def make_domain(name: str) -> PlanarDomain:
    """'tunnels', 'door-key', 'rescaled-door-key', 'maze:PATH' (a shipped maze also by its bare name),
    'pointmaze:umaze|medium|large' (MuJoCo, `cigan.domains.pointmaze`), or recorded
    data: 'PATH.npz' or 'minari:DATASET_ID' with options (`cigan.sources.domain.data_name`)."""
    from cigan.sources.domain import is_data_name, make_data_domain

    if is_data_name(name):
        return make_data_domain(name)
    if name in DOMAINS:
        return DOMAINS[name]()
    prefix, sep, argument = name.partition(":")
    if sep and prefix in FAMILIES:
        return FAMILIES[prefix](argument)
    raise CiganError(f"unknown domain {name!r}, expected one of {', '.join(DOMAINS)}, maze:PATH, "
                     "pointmaze:umaze|medium|large, PATH.npz or minari:DATASET_ID")


__all__ = ["DOMAINS", "FAMILIES", "PAPER_DOMAINS", "KeyRegion", "PlanarDomain", "Verdict", "Wall", "make_domain",
           "shipped_model", "shipped_domains"]
