"""What one rope tab draws in its scene (`client.scene`, nodes under /rope): the point cloud of the encoded data
frames with their thumbnails, the start and goal markers, and a plan's latent path with billboards of its generated
frames. The caller batches these with its panel changes (`client.atomic`) under the tab's scene lock.
"""

from __future__ import annotations

import numpy as np
import viser

from explorer.rope_state import BILLBOARD_WXYZ, RopeWorld, to_uint8, upright

THUMB = 0.1
"""Side of a data thumbnail in the latent view."""
BILLBOARD = 0.16
"""Side of a generated frame along the plan."""
LIFT = 0.13
"""Generated frames float this far above their point of the path."""
START_COLOUR, GOAL_COLOUR, PATH_COLOUR = (40, 170, 60), (210, 40, 40), (240, 120, 20)


class RopeScene:
    """The scene nodes of one rope tab."""

    def __init__(self, scene: viser.SceneApi) -> None:
        self.scene = scene
        self.cloud = None
        """The point cloud of the data frames (None until the world is drawn)."""
        self.thumbs: list = []
        """The frame thumbnails among the points."""

    def draw_world(self, w: RopeWorld, colour_by: str, show_thumbnails: bool) -> None:
        """The point cloud coloured by `colour_by`, and the thumbnails (shown if `show_thumbnails`)."""
        sc = self.scene
        self.cloud = sc.add_point_cloud("/rope/cloud", points=w.points, colors=w.colours(colour_by),
                                        point_size=0.018, point_shape="circle", precision="float32")
        self.thumbs = [sc.add_image(f"/rope/thumbs/{k}", image=upright(w.thumbnail(int(w.index[r]))),
                                    render_width=THUMB, render_height=THUMB, format="png", wxyz=BILLBOARD_WXYZ,
                                    position=tuple(map(float, w.points[r])), visible=show_thumbnails)
                       for k, r in enumerate(w.thumb_rows)]

    def recolour(self, colours: np.ndarray) -> None:
        if self.cloud is not None:
            self.cloud.colors = colours

    def show_thumbnails(self, shown: bool) -> None:
        for t in self.thumbs:
            t.visible = shown

    def draw_ends(self, w: RopeWorld, start: int | None, goal: int | None) -> None:
        """Markers of the start and goal frames (data indices; None: none); removes the plan drawn."""
        sc = self.scene
        sc.remove_by_name("/rope/plan")
        for name, i, colour in (("start", start, START_COLOUR), ("goal", goal, GOAL_COLOUR)):
            if i is None:
                sc.remove_by_name(f"/rope/{name}")
                continue
            row = int(np.searchsorted(w.index, i))
            sc.add_icosphere(f"/rope/{name}", radius=0.03, color=colour, position=tuple(map(float, w.points[row])))

    def draw_plan(self, w: RopeWorld, plan) -> None:
        """The plan's latent path, lines from the picked frames to its ends, and its generated frames above it."""
        sc = self.scene
        p = plan.points
        sc.remove_by_name("/rope/plan")
        sc.add_line_segments("/rope/plan/path", points=np.stack([p[:-1], p[1:]], axis=1), colors=PATH_COLOUR,
                             thickness=4.0, thickness_units="screen")
        picked = w.points[np.searchsorted(w.index, [plan.i_start, plan.i_goal])]
        # the plan's ends are the model's encoding of the picked frames: show how far that lands from the cloud
        sc.add_line_segments("/rope/plan/ends", points=np.stack([picked, p[[0, -1]]], axis=1),
                             colors=(120, 120, 120), thickness=1.5, thickness_units="screen")
        lifted = p + np.array([0.0, 0.0, LIFT], np.float32)
        sc.add_line_segments("/rope/plan/stems", points=np.stack([p, lifted - [0, 0, BILLBOARD / 2]], axis=1),
                             colors=(150, 150, 150), thickness=1.0, thickness_units="screen")
        tiles = to_uint8(plan.frames, 2)
        for t in range(len(p)):
            sc.add_image(f"/rope/plan/frame{t:02d}", image=upright(tiles[t]), render_width=BILLBOARD,
                         render_height=BILLBOARD, format="png", wxyz=BILLBOARD_WXYZ,
                         position=tuple(map(float, lifted[t])))
