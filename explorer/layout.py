"""Where things sit in the 3D scene, and picking: turning a click ray into a map and an observation.

World frame (+z up). Map copy i (one per compared method) covers x ∈ cx_i + [-1, 1], y ∈ [-1, 1]; on door-key
domains the "has key" world is a second layer stacked LAYER_GAP above the "no key" one. Each method's latent
view sits behind its map at y ≈ LATENT_Y. Plain numpy: no viser here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cigan.domains import PlanarDomain
from explorer.projection import projection

MAP_GAP = 0.4
"""Space between the two map copies."""
LAYER_GAP = 0.9
"""Height of the "has key" layer above the "no key" one."""
LATENT_Y = 3.6
LATENT_Z = 1.0
LATENT_HALF = 0.9
"""Latent views are scaled into a cube of this half-size."""
OFF_MAP_MARGIN = 0.6
"""A click that lands within this distance of a map (but not on it) is reported as "off the map"."""
DEFAULT_FOV = 1.309  # viser's default vertical field of view, radians


@dataclass(frozen=True)
class Layer:
    key: float
    """The key flag of observations on this layer (0 without the key, key_scale with it)."""
    z: float
    label: str


@dataclass(frozen=True)
class Pick:
    """Where a click ray met a map: `on_map` False means near a map but outside [-1, 1]²."""

    map_index: int
    layer_index: int
    obs: np.ndarray
    on_map: bool


@dataclass(frozen=True)
class CameraPreset:
    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    up: tuple[float, float, float]


class MapLayout:
    def __init__(self, domain: PlanarDomain, n_maps: int = 2) -> None:
        self.domain = domain
        self.n_maps = n_maps
        self.projection = projection(domain)
        """Observations ↔ map points: the identity, or a PCA plane for data of more than two dimensions."""
        self.centres_x = [(i - (n_maps - 1) / 2) * (2.0 + MAP_GAP) for i in range(n_maps)]
        self.layers = [Layer(0.0, 0.0, "no key")]
        if domain.key is not None:
            self.layers.append(Layer(domain.key_scale, LAYER_GAP, "has key"))

    # ------------------------------------------------------------------ coordinates
    def layer_of(self, obs: np.ndarray) -> np.ndarray:
        """Layer index of each observation (n, obs_dim)."""
        obs = np.atleast_2d(np.asarray(obs, dtype=np.float64))
        if self.domain.key is None:
            return np.zeros(len(obs), dtype=int)
        return self.domain.has_key(obs).astype(int)

    def to_world(self, map_index: int, obs: np.ndarray, lift: float = 0.0) -> np.ndarray:
        """(n, 3) world points of observations on map copy `map_index`, `lift` above their layer."""
        obs = np.atleast_2d(np.asarray(obs, dtype=np.float64))
        z = np.array([layer.z for layer in self.layers])[self.layer_of(obs)] + lift
        xy = self.projection.to_map(obs)
        return np.stack([xy[:, 0] + self.centres_x[map_index], xy[:, 1], z], axis=1)

    def latent_origin(self, map_index: int) -> np.ndarray:
        return np.array([self.centres_x[map_index], LATENT_Y, LATENT_Z])

    def obs_on_layer(self, x: float, y: float, layer_index: int) -> np.ndarray:
        if not self.projection.flat:  # the training observation nearest to the click in the PCA plane
            return self.projection.from_map([[x, y]])[0]
        if self.domain.key is None:
            return np.array([x, y], dtype=np.float64)
        return np.array([x, y, self.layers[layer_index].key], dtype=np.float64)

    # ------------------------------------------------------------------ picking
    def pick(self, origin, direction, layers: list[int] | None = None) -> Pick | None:
        """The first layer plane hit by the ray on any map copy; None when the click is nowhere near a map.

        `layers`: the layer indices that may be picked (e.g. only visible ones); all by default.
        """
        o, d = np.asarray(origin, dtype=np.float64), np.asarray(direction, dtype=np.float64)
        allowed = range(len(self.layers)) if layers is None else layers
        hits = []
        for li in allowed:
            if abs(d[2]) < 1e-12:
                continue
            t = (self.layers[li].z - o[2]) / d[2]
            if t > 0:
                hits.append((t, li, o + t * d))
        hits.sort(key=lambda h: h[0])
        near: Pick | None = None
        for _, li, p in hits:
            for mi, cx in enumerate(self.centres_x):
                x, y = p[0] - cx, p[1]
                if abs(x) <= 1.0 and abs(y) <= 1.0:
                    return Pick(mi, li, self.obs_on_layer(x, y, li), True)
                if near is None and abs(x) <= 1 + OFF_MAP_MARGIN and abs(y) <= 1 + OFF_MAP_MARGIN:
                    near = Pick(mi, li, self.obs_on_layer(x, y, li), False)
        return near

    # ------------------------------------------------------------------ cameras
    def top_camera(self, aspect: float = 16 / 9, fov: float = DEFAULT_FOV, fill: float = 0.66,
                   left: float = 0.03) -> CameraPreset:
        """Straight down on the map copies (+y up on screen), filling `fill` of the width from `left`, which
        leaves the right of the canvas to the GUI panel."""
        half_w = (self.centres_x[-1] - self.centres_x[0]) / 2 + 1.05
        th = np.tan(fov / 2)
        h = half_w / (fill * th * aspect)
        h = max(h, 1.1 / th)  # the maps' height must fit too
        shift = (0.5 - (left + fill / 2)) * 2 * h * th * aspect
        top = float(self.layers[-1].z)
        cx = float(np.mean(self.centres_x) + shift)
        return CameraPreset((cx, 0.0, top + float(h)), (cx, 0.0, top), (0.0, 1.0, 0.0))

    def default_camera(self) -> CameraPreset:
        """From above for flat domains; oblique where two key layers are stacked."""
        return self.top_camera() if len(self.layers) == 1 else self.oblique_camera()

    def oblique_camera(self) -> CameraPreset:
        """From the front and above: both key layers visible."""
        z = float(self.layers[-1].z) / 2
        return CameraPreset((0.55, -3.2, 2.4 + z), (0.55, 0.15, z), (0.0, 0.0, 1.0))

    def latent_camera(self) -> CameraPreset:
        """Looking at the latent views from the front, a good start to orbit them."""
        c = np.mean([self.latent_origin(i) for i in range(self.n_maps)], axis=0)
        look = (float(c[0]) + 0.5, float(c[1]), float(c[2]))  # a little right of centre: the panel is on the right
        return CameraPreset((look[0], look[1] - 3.3, look[2] + 1.7), look, (0.0, 0.0, 1.0))


CLICK_LAYERS = ("top visible layer", "no key", "has key")


def pickable_layers(n_layers: int, show_key_layer: bool, choice: str = CLICK_LAYERS[0]) -> list[int]:
    """Which layers a click may land on: the chosen one, or every visible one (the top one wins)."""
    if n_layers == 1:
        return [0]
    if choice == "no key":
        return [0]
    if choice == "has key":
        return [1]
    return [0, 1] if show_key_layer else [0]


def world_to_pixel(x: float, y: float, z: float, camera_position, fov: float, aspect: float, width: int,
                   height: int) -> tuple[float, float]:
    """Pixel of world point (x, y, z) for a camera looking straight down (+y up on screen); used by the tests."""
    h = camera_position[2] - z
    th = np.tan(fov / 2)
    return ((0.5 + (x - camera_position[0]) / (h * th * aspect) / 2) * width,
            (0.5 - (y - camera_position[1]) / (h * th) / 2) * height)


def project_to_pixel(point, camera_position, look_at, up, fov: float, aspect: float, width: int,
                     height: int) -> tuple[float, float]:
    """Pixel of a world point for any pinhole camera (position, look-at point, up direction, vertical fov in
    radians), as three.js draws it; used by the tests."""
    eye, p = np.asarray(camera_position, float), np.asarray(point, float)
    forward = np.asarray(look_at, float) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(up, float))
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    v = p - eye
    depth = v @ forward
    th = np.tan(fov / 2)
    return ((0.5 + (v @ right) / (depth * th * aspect) / 2) * width,
            (0.5 - (v @ true_up) / (depth * th) / 2) * height)
