"""Overhead maps drawn from the layout, for pictures and for probes that plot trajectories.

World-to-pixel transform, with ``k = pixels_per_cell / cell_size`` pixels per metre and a map of
``H`` cells high::

    col = x · k            row = (H · cell_size − y) · k

so the image's top-left corner is the world's north-west corner and north is up. :meth:`TopDownMap.to_pixel`
implements it; probes must use that method rather than re-deriving it.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from tolman.layout import CURTAIN, GOAL_DIGITS, GOAL_ZONE, SPAWN, WALL, Layout

_COLORS = {
    WALL: (60, 60, 70),
    SPAWN: (110, 150, 235),
    GOAL_ZONE: (235, 120, 110),
    CURTAIN: (200, 60, 80),
}
_FLOOR = (225, 222, 210)


class TopDownMap:
    """Draws a layout from above; cheap enough to call every step for videos."""

    def __init__(self, layout: Layout) -> None:
        self.layout = layout

    def to_pixel(self, x: np.ndarray | float, y: np.ndarray | float, pixels_per_cell: int) -> tuple:
        """World metres → (col, row) pixel coordinates, as floats (vectorised over arrays)."""
        k = pixels_per_cell / self.layout.cell_size
        return np.asarray(x) * k, (self.layout.height * self.layout.cell_size - np.asarray(y)) * k

    def base(self, pixels_per_cell: int) -> np.ndarray:
        lay = self.layout
        grid = np.empty((lay.height, lay.width, 3), dtype=np.uint8)
        for r, row in enumerate(lay.rows):
            for c, ch in enumerate(row):
                grid[r, c] = _COLORS.get(ch, (245, 215, 90) if ch in GOAL_DIGITS else _FLOOR)
        return cv2.resize(grid, (lay.width * pixels_per_cell, lay.height * pixels_per_cell),
                          interpolation=cv2.INTER_NEAREST)

    def draw(
        self,
        pixels_per_cell: int = 16,
        *,
        agent: tuple[float, float, float] | None = None,
        goal: tuple[float, float] | None = None,
        goal_radius: tuple[float, int] | None = None,
        discs: np.ndarray | None = None,
        markers: list[tuple[float, float, tuple[int, int, int]]] | None = None,
        trajectory: np.ndarray | None = None,
    ) -> np.ndarray:
        """RGB uint8 map. ``trajectory`` is an (N, 2) array of world (x, y) positions."""
        if not isinstance(pixels_per_cell, int) or pixels_per_cell < 2:
            raise ValueError(f"pixels_per_cell must be an int >= 2, got {pixels_per_cell!r}")
        img = self.base(pixels_per_cell)
        k = pixels_per_cell / self.layout.cell_size

        def px(x: float, y: float) -> tuple[int, int]:
            c, r = self.to_pixel(x, y, pixels_per_cell)
            return round(float(c)), round(float(r))

        if goal is not None and goal_radius is not None:
            radius, norm = goal_radius
            center = px(*goal)
            if norm == 1:  # a Manhattan ball is a diamond
                rr = radius * k
                pts = np.array([[center[0] + rr, center[1]], [center[0], center[1] + rr],
                                [center[0] - rr, center[1]], [center[0], center[1] - rr]], dtype=np.int32)
                cv2.polylines(img, [pts], True, (40, 170, 60), 1, cv2.LINE_AA)
            else:
                cv2.circle(img, center, round(radius * k), (40, 170, 60), 1, cv2.LINE_AA)
        if discs is not None:
            for x, y, r in np.asarray(discs).reshape(-1, 3):
                cv2.circle(img, px(x, y), max(1, round(r * k)), (120, 100, 160), -1, cv2.LINE_AA)
        for x, y, color in markers or []:
            cv2.circle(img, px(x, y), max(2, pixels_per_cell // 4), color, -1, cv2.LINE_AA)
        if trajectory is not None:  # any (N, 2) sequence of world (x, y): an array, a list of pairs
            trajectory = np.asarray(trajectory, dtype=float)
            if trajectory.ndim != 2 or trajectory.shape[1] != 2:
                raise ValueError(f"trajectory must be (N, 2) world (x, y) positions, got shape {trajectory.shape}")
        if trajectory is not None and len(trajectory) > 1:
            cols, rows = self.to_pixel(trajectory[:, 0], trajectory[:, 1], pixels_per_cell)
            pts = np.stack([cols, rows], axis=1).round().astype(np.int32)
            cv2.polylines(img, [pts], False, (30, 90, 200), 1, cv2.LINE_AA)
        if goal is not None:
            cv2.drawMarker(img, px(*goal), (20, 140, 40), cv2.MARKER_STAR, max(6, pixels_per_cell // 2), 2)
        if agent is not None:
            x, y, yaw = agent
            size = 0.35 * pixels_per_cell
            tip = (x + math.cos(yaw) * size / k, y + math.sin(yaw) * size / k)
            left = (x + math.cos(yaw + 2.5) * size / k, y + math.sin(yaw + 2.5) * size / k)
            right = (x + math.cos(yaw - 2.5) * size / k, y + math.sin(yaw - 2.5) * size / k)
            tri = np.array([px(*tip), px(*left), px(*right)], dtype=np.int32)
            cv2.fillPoly(img, [tri], (20, 20, 20), cv2.LINE_AA)
        return img
