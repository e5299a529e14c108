"""Drawing into a viser scene (one tab's `client.scene`): map copies, cluster maps, graphs, plans, latent views.

Every function takes a scene API and plain arrays and returns the handles it made; node names are the only
shared vocabulary with the modules that draw a tab (`explorer.view`, `explorer.pane_drawing`; see `names`). No
logic lives here.
"""

from __future__ import annotations

import numpy as np

from cigan.domains import PlanarDomain
from explorer.colouring import DOOR, KEY, WALL
from explorer.graph import Edges, edge_colours, segments, strength_class
from explorer.layout import LATENT_HALF, MapLayout

FLOOR = (236, 236, 232)
WALL_HEIGHT = 0.02
FEASIBLE, INFEASIBLE = (20, 160, 60), (215, 40, 40)
IMAGINED = (150, 110, 200)
"""The faint cloud of observations the generator hallucinated (the imagined protocol's graph nodes)."""
START, GOAL = (30, 110, 230), (235, 120, 20)
THICKNESS = (1.5, 3.0, 5.0)  # screen px per edge-strength class


class names:
    @staticmethod
    def map(i: int) -> str:
        return f"/map{i}"

    @staticmethod
    def layer(i: int, li: int) -> str:
        return f"/map{i}/layer{li}"

    @staticmethod
    def plan(i: int) -> str:
        return f"/map{i}/plan"

    @staticmethod
    def graph(i: int) -> str:
        return f"/map{i}/graph"

    @staticmethod
    def data(i: int) -> str:
        return f"/map{i}/data"

    @staticmethod
    def imagined(i: int) -> str:
        return f"/map{i}/imagined"

    @staticmethod
    def latent(i: int) -> str:
        return f"/latent{i}"

    @staticmethod
    def latent_nodes(i: int) -> str:
        return f"/latent{i}/nodes"


def icosahedron() -> tuple[np.ndarray, np.ndarray]:
    """Unit icosahedron (12 vertices, 20 faces): the shape of the clickable graph nodes."""
    p = (1 + 5 ** 0.5) / 2
    v = np.array([[-1, p, 0], [1, p, 0], [-1, -p, 0], [1, -p, 0], [0, -1, p], [0, 1, p], [0, -1, -p], [0, 1, -p],
                  [p, 0, -1], [p, 0, 1], [-p, 0, -1], [-p, 0, 1]], dtype=np.float64)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
                  [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
                  [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]], dtype=np.int32)
    return v / np.linalg.norm(v[0]), f


def _box(scene, name: str, rect, z: float, color, height: float = WALL_HEIGHT, **kw):
    xmin, xmax, ymin, ymax = rect
    return scene.add_box(name, color=color, dimensions=(xmax - xmin, ymax - ymin, height),
                         position=((xmin + xmax) / 2, (ymin + ymax) / 2, z + height / 2), **kw)


def draw_domain(scene, layout: MapLayout, i: int) -> None:
    """Floor, walls, door and key region of map copy i, on each key layer."""
    d: PlanarDomain = layout.domain
    cx = layout.centres_x[i]
    for li, layer in enumerate(layout.layers):
        base = names.layer(i, li)
        scene.add_box(f"{base}/floor", color=FLOOR, dimensions=(2.0, 2.0, 0.01), position=(cx, 0.0, layer.z - 0.006))
        for j, w in enumerate(d.walls):
            _box(scene, f"{base}/walls/{j}", (w.xmin + cx, w.xmax + cx, w.ymin, w.ymax), layer.z, tuple(WALL))
        if d.door is not None:
            r = d.door
            closed = layer.key < d.key_scale / 2
            _box(scene, f"{base}/door", (r.xmin + cx, r.xmax + cx, r.ymin, r.ymax), layer.z, tuple(DOOR),
                 wireframe=not closed, opacity=None if closed else 0.6)
        if d.key is not None:
            scene.add_cylinder(f"{base}/key", radius=d.key.radius, height=0.004, color=tuple(KEY), opacity=0.55,
                               wxyz=(1.0, 0.0, 0.0, 0.0), position=(d.key.x + cx, d.key.y, layer.z + 0.004))
        if len(layout.layers) > 1:
            scene.add_label(f"{base}/label", layer.label, position=(cx - 1.0, -1.08, layer.z),
                            font_screen_scale=0.8, anchor="top-left")


def draw_title(scene, layout: MapLayout, i: int, text: str):
    """The method's name and verdict above map copy i."""
    return scene.add_label(f"{names.map(i)}/title", text, position=(layout.centres_x[i] - 1.0, 1.04,
                                                                    float(layout.layers[-1].z)),
                           font_screen_scale=1.1, anchor="bottom-left")


def draw_cluster_map(scene, layout: MapLayout, i: int, li: int, image: np.ndarray, visible: bool = True):
    cx, z = layout.centres_x[i], layout.layers[li].z
    return scene.add_image(f"{names.layer(i, li)}/clusters", image=image, render_width=2.0, render_height=2.0,
                           format="png", position=(cx, 0.0, z + 0.001), cast_shadow=False, receive_shadow=False,
                           visible=visible)


def draw_edges(scene, name: str, points: np.ndarray, edges: Edges, visible: bool = True) -> int:
    """Edges between node positions (K, 3), in three thickness classes by strength; returns how many were drawn."""
    scene.remove_by_name(name)
    seg, keep = segments(points, edges)
    if len(seg) == 0:
        return 0
    p = edges.p[keep]
    cls = strength_class(p)
    colours = np.repeat(edge_colours(p)[:, None, :], 2, axis=1)
    for c in range(3):
        m = cls == c
        if m.any():
            scene.add_line_segments(f"{name}/strength{c}", points=seg[m].astype(np.float32), colors=colours[m],
                                    thickness=THICKNESS[c], thickness_units="screen", visible=visible)
    return len(seg)


def draw_map_graph(scene, layout: MapLayout, i: int, centres: np.ndarray, edges: Edges, visible: bool) -> int:
    ok = np.isfinite(centres).all(axis=1)
    pts = np.full((len(centres), 3), np.nan)
    pts[ok] = layout.to_world(i, centres[ok], lift=0.03)
    n = draw_edges(scene, names.graph(i), pts, edges, visible)
    if ok.any():
        scene.add_point_cloud(f"{names.graph(i)}/centres", points=pts[ok].astype(np.float32),
                              colors=(30, 30, 40), point_size=0.025, point_shape="circle", precision="float32",
                              visible=visible)
    return n


def draw_data(scene, layout: MapLayout, i: int, obs: np.ndarray, colours: np.ndarray, visible: bool):
    return scene.add_point_cloud(names.data(i), points=layout.to_world(i, obs, lift=0.01).astype(np.float32),
                                 colors=colours, point_size=0.012, point_shape="circle", precision="float32",
                                 visible=visible)


def draw_imagined(scene, layout: MapLayout, i: int, nodes: np.ndarray | None):
    """The imagined protocol's hallucinated observations on map copy i, as a faint point cloud (None: removed)."""
    scene.remove_by_name(names.imagined(i))
    if nodes is None or len(nodes) == 0:
        return None
    return scene.add_point_cloud(names.imagined(i), points=layout.to_world(i, nodes, lift=0.008).astype(np.float32),
                                 colors=IMAGINED, point_size=0.008, point_shape="circle", precision="float32")


def draw_marker(scene, name: str, position: np.ndarray | None, color, radius: float = 0.035):
    """A sphere marker at `position` (None: removed). A marker already drawn under `name` is moved: each name has
    one colour and radius, and a new scene node costs about ten times a moved one (viser builds its handle)."""
    if position is None:
        scene.remove_by_name(name)
        return None
    position = tuple(map(float, position))
    handle = scene.get_handle_by_name(name)
    if handle is not None:
        handle.position = position
        return handle
    return scene.add_icosphere(name, radius=radius, color=color, subdivisions=2, position=position)


def draw_plan(scene, layout: MapLayout, i: int, start, goal, waypoints: np.ndarray | None, feasible: bool) -> None:
    """Start and goal markers, and the walkthrough (polyline + decoded waypoint markers) on map copy i."""
    base = names.plan(i)
    for name, point, colour in (("start", start, START), ("goal", goal, GOAL)):
        draw_marker(scene, f"{base}/{name}", None if point is None else layout.to_world(i, point, lift=0.04)[0],
                    colour)
    scene.remove_by_name(f"{base}/path")
    scene.remove_by_name(f"{base}/waypoints")
    if waypoints is None:
        return
    w = layout.to_world(i, waypoints, lift=0.05)
    colour = FEASIBLE if feasible else INFEASIBLE
    seg = np.stack([w[:-1], w[1:]], axis=1).astype(np.float32)
    if len(seg):
        scene.add_line_segments(f"{base}/path", points=seg, colors=colour, thickness=4.0, thickness_units="screen")
    if len(w) > 2:
        scene.add_point_cloud(f"{base}/waypoints", points=w[1:-1].astype(np.float32), colors=colour,
                              point_size=0.035, point_shape="diamond", precision="float32")


def draw_latent(scene, layout: MapLayout, i: int, points: np.ndarray, colours: np.ndarray, nodes: np.ndarray,
                node_colours: np.ndarray, edges: Edges | None, show_graph: bool, title: str = ""):
    """The latent cloud, a wire cube around it, graph edges and clickable nodes; returns (nodes handle or None,
    the abstract state of each node instance)."""
    base = names.latent(i)
    scene.remove_by_name(base)
    o = layout.latent_origin(i)
    h = LATENT_HALF
    scene.add_box(f"{base}/frame", color=(150, 150, 160), dimensions=(2 * h, 2 * h, 2 * h), wireframe=True,
                  position=tuple(o))
    scene.add_label(f"{base}/title", title, position=(o[0] - h, o[1] - h, o[2] + h), font_screen_scale=1.0,
                    anchor="bottom-left")
    scene.add_point_cloud(f"{base}/points", points=(o + h * points).astype(np.float32), colors=colours,
                          point_size=0.02, point_shape="circle", precision="float32")
    ok = np.isfinite(nodes).all(axis=1) if len(nodes) else np.zeros(0, bool)
    if edges is not None and len(nodes):
        draw_edges(scene, f"{base}/edges", o + h * nodes, edges, show_graph)
    if not ok.any():
        return None, np.zeros(0, int)
    v, f = icosahedron()
    pos = (o + h * nodes[ok]).astype(np.float32)
    handle = scene.add_batched_meshes_simple(
        f"{base}/nodes", vertices=(0.05 * v).astype(np.float32), faces=f,
        batched_wxyzs=np.tile(np.array([1.0, 0, 0, 0], np.float32), (len(pos), 1)), batched_positions=pos,
        batched_colors=node_colours[ok])
    return handle, np.flatnonzero(ok)  # instance index → abstract state


def draw_latent_path(scene, layout: MapLayout, i: int, nodes: np.ndarray, states, feasible: bool,
                     ends: np.ndarray | None) -> None:
    """Highlight the abstract path through the latent nodes, and the start / goal projections."""
    base = f"{names.latent(i)}/path"
    scene.remove_by_name(f"{base}/line")
    o, h = layout.latent_origin(i), LATENT_HALF
    for k, (name, c) in enumerate((("start", START), ("goal", GOAL))):
        p = None if ends is None else ends[k]
        shown = p is not None and np.isfinite(p).all()  # no goal yet: NaN
        draw_marker(scene, f"{base}/{name}", o + h * p if shown else None, c, radius=0.03)
    if states is None or len(nodes) == 0:
        return
    idx = [int(s) for s in states if isinstance(s, (int, np.integer)) or np.ndim(s) == 0]
    pts = o + h * nodes[idx]
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) >= 2:
        scene.add_line_segments(base + "/line", points=np.stack([pts[:-1], pts[1:]], 1).astype(np.float32),
                                colors=FEASIBLE if feasible else INFEASIBLE, thickness=5.0, thickness_units="screen")
