"""The paper's 2D domains and user mazes, behind one interface (`PlanarDomain`)."""

from __future__ import annotations

from pathlib import Path

from cigan.domains.base import KeyRegion, PlanarDomain, Verdict, Wall
from cigan.domains.doorkey import door_key
from cigan.domains.maze import load_maze
from cigan.domains.tunnels import tunnels
from cigan.errors import CiganError
from cigan.names import ASSETS_DIR

PAPER_DOMAINS = ("tunnels", "door-key", "rescaled-door-key")
ASSETS = Path(__file__).resolve().parents[2] / ASSETS_DIR


def make_domain(name: str) -> PlanarDomain:
    """'tunnels', 'door-key', 'rescaled-door-key', 'maze:PATH' (a shipped maze also by its bare name),
    'pointmaze:umaze|medium|large' (MuJoCo, `cigan.domains.pointmaze`), or recorded
    data: 'PATH.npz' or 'minari:DATASET_ID' with options (`cigan.sources.domain.data_name`)."""
    from cigan.sources.domain import is_data_name, make_data_domain

    if is_data_name(name):
        return make_data_domain(name)
    if name == "tunnels":
        return tunnels()
    if name == "door-key":
        return door_key(1.0)
    if name == "rescaled-door-key":
        return door_key(0.1)
    if name.startswith("pointmaze:"):
        from cigan.domains.pointmaze import pointmaze

        return pointmaze(name[len("pointmaze:"):])
    if name.startswith("maze:"):
        path = Path(name[5:])
        shipped = ASSETS / "mazes" / f"{name[5:]}.txt"
        return load_maze(shipped if not path.exists() and shipped.exists() else path, name)
    raise CiganError(f"unknown domain {name!r}, expected one of {', '.join(PAPER_DOMAINS)}, maze:PATH, "
                     "pointmaze:umaze|medium|large, PATH.npz or minari:DATASET_ID")


__all__ = ["PAPER_DOMAINS", "KeyRegion", "PlanarDomain", "Verdict", "Wall", "make_domain"]
