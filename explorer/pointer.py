"""The one module that touches viser's pointer API (it has changed between versions; see shared/notes/viser.md).

It turns viser click events into two plain dataclasses, `Ray` (a click anywhere in the scene) and `NodeClick`
(a click on a clickable node, with the batched instance index), and hands them to plain callbacks. Nothing else
in the explorer imports viser's event types. The numbers come from the client, so they are checked first
(`explorer.security`): a ray that is not finite and bounded, or an instance index that is not a non-negative
integer, is dropped (and logged), never used.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Callable

import numpy as np
import viser

from explorer.security import check_ray, valid_instance

log = logging.getLogger("explorer.security")


@dataclass(frozen=True)
class Ray:
    client_id: int
    origin: np.ndarray
    direction: np.ndarray
    """Unit direction of the click ray, world coordinates."""


@dataclass(frozen=True)
class NodeClick:
    client_id: int
    name: str
    instance: int | None
    """Index of the clicked instance of a batched mesh (None for a single mesh)."""


def on_scene_click(server: viser.ViserServer, callback: Callable[[Ray], None]) -> None:
    """Call `callback` for every click in the 3D scene of any tab (a press without drag: orbiting still works).

    The callback runs on viser's event loop, in the order the clicks arrived, so it must not block: it hands the
    click to its tab (`explorer.tabs.TabHost._on_ray` queues it on the tab's own worker)."""

    @server.scene.on_click()  # viser 1.1.1: the parentheses are required
    async def _(event: viser.SceneClickEvent) -> None:  # async: on the event loop, in arrival order
        ray = check_ray(event.ray_origin, event.ray_direction)
        if ray is None:
            log.warning("explorer: client %s: ignored a click with an invalid ray (origin %.80r, direction %.80r)",
                        event.client_id, event.ray_origin, event.ray_direction)
            return
        callback(Ray(int(event.client_id), *ray))


def on_node_click(handle, callback: Callable[[NodeClick], None]) -> None:
    """Call `callback` when the node (a mesh or batched mesh handle) is clicked: on viser's event loop, in arrival
    order, so it must not block (the view queues the click on its tab's worker)."""
    name = handle.name

    @handle.on_click
    async def _(event) -> None:
        if not valid_instance(event.instance_index):
            log.warning("explorer: client %s: ignored a click on %s with instance %.80r", event.client_id, name,
                        event.instance_index)
            return
        callback(NodeClick(int(event.client_id), name, None if event.instance_index is None
                           else int(event.instance_index)))
