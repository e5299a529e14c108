"""The two planning protocols, named the same in the library, the CLI (`--protocol`), the harness JSON and the
README:
  * "imagined": at plan time only the trained model is used — no training observation, count table or route is
    read (the clustering baselines' centroid plans count here: their graph is counted from data at fit time);
  * "data": data-assisted — the planner may also read the training data (data graphs, routes, the replay graph).
"""

from __future__ import annotations

from cigan.errors import CiganError
from cigan.names import PROTOCOLS
from cigan.names import Protocol as PlanningProtocol

__all__ = ["PROTOCOLS", "PlanningProtocol", "check_protocol"]


def check_protocol(protocol: str) -> str:
    """`protocol`, or a CiganError naming the known ones."""
    if protocol not in PROTOCOLS:
        raise CiganError(f"protocol must be one of {', '.join(PROTOCOLS)}, got {protocol!r}")
    return protocol
