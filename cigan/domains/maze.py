"""User mazes: any occupancy grid in a text file (`maze:PATH`).

Format: one row per line; `1` or `#` is a wall cell, `0` or `.` a free cell; every row has the same length.
Columns span x ∈ [-1, 1] left to right, rows span y ∈ [-1, 1] with row 0 at the top (y = +1), so a cell is
2/ncols wide and 2/nrows high. Wall cells are merged into maximal rectangles (runs along a row, then stacks of
identical runs) so that the oracle and the ground truth test few rectangles. Data: 1000 walks × 100 steps of
N(0, 0.05²) from uniform free starts, pairs with k ~ U{5..9}, as on tunnels.

Limits (each a clear error): the file must be a regular file of at most 4 MiB of UTF-8 text (a byte-order mark and
CRLF line ends are accepted); at most 1000 rows and 1000 columns; at most 100 wall rectangles after merging. The
last bound comes from the ground truth: its visibility graph over the rectangles' corners costs O(R³) time and
O(R³) memory at once (measured: 139 rectangles 7.7 s and 1.4 GB, 322 rectangles 80 s and 19 GB); the shipped
mazes have 4 to 10.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cigan.domains.base import PlanarDomain, Wall
from cigan.errors import CiganError
from cigan.io import read_text_capped

WALL, FREE = set("1#"), set("0.")
MAX_SIDE = 1000
"""Most rows, and most columns, of a maze grid."""
MAX_WALL_RECTS = 100
"""Most wall rectangles after merging (see the module doc: the ground truth is cubic in them)."""
MAX_FILE_BYTES = 4 << 20


def parse_grid(text: str, source: str = "<grid>") -> np.ndarray:
    """Parse a grid to a bool array (rows, cols), True = wall. Raises CiganError naming line and column."""
    lines = [ln.rstrip("\r\n \t") for ln in text.removeprefix("\ufeff").splitlines()]
    while lines and not lines[-1]:
        lines.pop()
    if not lines:
        raise CiganError(f"{source}: the grid is empty, expected rows of '1'/'#' (wall) and '0'/'.' (free)")
    width = len(lines[0])
    if len(lines) > MAX_SIDE or width > MAX_SIDE:
        raise CiganError(f"{source}: the grid is {len(lines)} rows × {width} columns, expected at most "
                         f"{MAX_SIDE} × {MAX_SIDE}")
    for r, line in enumerate(lines):
        if not line:
            raise CiganError(f"{source}: line {r + 1} is empty, expected a row of cells (blank lines are allowed "
                             "only at the end)")
        if len(line) != width:
            raise CiganError(f"{source}: line {r + 1} has {len(line)} cells, expected {width} like line 1 "
                             "(the grid must be rectangular)")
        for c, ch in enumerate(line):
            if ch not in WALL and ch not in FREE:
                raise CiganError(f"{source}: line {r + 1}, column {c + 1}: character {ch!r} is not allowed, "
                                 "expected '1' or '#' (wall) or '0' or '.' (free)")
    grid = np.array([[ch in WALL for ch in line] for line in lines], dtype=bool)
    if grid.all():
        raise CiganError(f"{source}: the grid has no free cell")
    return grid


def grid_walls(grid: np.ndarray, source: str = "<grid>", limit: int | None = MAX_WALL_RECTS) -> list[Wall]:
    """Merge wall cells into rectangles in map coordinates; `CiganError` as soon as there are more than `limit`."""
    rows, cols = grid.shape
    runs: dict[tuple[int, int], int] = {}  # (c0, c1) -> first row of the open stack
    rects: list[tuple[int, int, int, int]] = []  # r0, r1 (inclusive), c0, c1 (exclusive)
    for r in range(rows + 1):
        here = set()
        if r < rows:
            padded = np.concatenate([[False], grid[r], [False]]).astype(np.int8)
            edges = np.flatnonzero(np.diff(padded))
            here = set(zip(edges[::2].tolist(), edges[1::2].tolist()))
        for span in list(runs):
            if span not in here:
                rects.append((runs.pop(span), r - 1, *span))
        if limit is not None and len(rects) + len(runs) > limit:  # open stacks become rectangles too
            raise CiganError(f"{source}: the walls merge into more than {limit} rectangles (by row {min(r + 1, rows)} "
                             f"of {rows}), expected at most {limit}: use fewer, larger wall blocks")
        for span in here:
            runs.setdefault(span, r)
    w, h = 2.0 / cols, 2.0 / rows
    return [Wall(f"cells rows {r0 + 1}-{r1 + 1}, columns {c0 + 1}-{c1}", -1 + c0 * w, -1 + c1 * w,
                 1 - (r1 + 1) * h, 1 - r0 * h) for r0, r1, c0, c1 in sorted(rects)]


def load_maze(path: str | Path, name: str | None = None) -> PlanarDomain:
    path = Path(path)
    text = read_text_capped(path, MAX_FILE_BYTES, "maze file")  # a regular file, capped: no FIFO, no /dev/zero
    grid = parse_grid(text, str(path))
    return PlanarDomain(
        name=name or f"maze:{path}",
        walls=grid_walls(grid, str(path)),
        step_std=0.05,
        k_range=(5, 9),
        n_trajectories=1000,
        trajectory_length=100,
        description=f"user maze {path.name}, {grid.shape[0]}×{grid.shape[1]} cells",
    )
