"""Kinematic agent: a disc that moves forward or turns, sliding along walls and objects.

Collision is solved on the layout grid in pure Python rather than by stepping Bullet: the agent is a disc,
walls are grid cells and obstacles are discs, which is exact enough for a 3-action navigator and costs a
few microseconds per step.
"""

from __future__ import annotations

import math

import numpy as np

TURN_LEFT, TURN_RIGHT = 1, 2


class Motion:
    """Moves a disc of ``agent_radius`` metres through a wall grid with disc obstacles."""

    def __init__(self, wall_mask: np.ndarray, cell_size: float, agent_radius: float, step_length: float,
                 turn_degrees: float) -> None:
        if not 0 < agent_radius < cell_size / 2:
            raise ValueError(f"agent_radius must be in (0, cell_size/2), got {agent_radius}")
        if not step_length > 0:
            raise ValueError(f"step_length must be > 0, got {step_length}")
        if not 0 < turn_degrees <= 180:
            raise ValueError(f"turn_degrees must be in (0, 180], got {turn_degrees}")
        self.walls = wall_mask
        self.rows, self.cols = wall_mask.shape
        self.cell = cell_size
        self.radius = agent_radius
        self.step_length = step_length
        self.turn = math.radians(turn_degrees)
        self.obstacles = np.zeros((0, 3))  # (x, y, radius) per obstacle, set per episode

    def set_obstacles(self, discs: np.ndarray) -> None:
        self.obstacles = np.asarray(discs, dtype=float).reshape(-1, 3)

    def _hits_wall(self, x: float, y: float) -> bool:
        r, s = self.radius, self.cell
        for col in range(int((x - r) // s), int((x + r) // s) + 1):
            for row_from_south in range(int((y - r) // s), int((y + r) // s) + 1):
                row = self.rows - 1 - row_from_south
                if not (0 <= row < self.rows and 0 <= col < self.cols) or self.walls[row, col]:
                    # Closest point of the cell's square to the disc centre.
                    cx = min(max(x, col * s), (col + 1) * s)
                    cy = min(max(y, row_from_south * s), (row_from_south + 1) * s)
                    if (x - cx) ** 2 + (y - cy) ** 2 < r * r:
                        return True
        return False

    def free(self, x: float, y: float) -> bool:
        """Whether the disc fits at (x, y)."""
        if self._hits_wall(x, y):
            return False
        if len(self.obstacles):
            d2 = (self.obstacles[:, 0] - x) ** 2 + (self.obstacles[:, 1] - y) ** 2
            if bool(np.any(d2 < (self.obstacles[:, 2] + self.radius) ** 2)):
                return False
        return True

    def step(self, x: float, y: float, yaw: float, action: int) -> tuple[float, float, float]:
        """Apply one action; a blocked forward move slides along the free axis, else stays put."""
        if action == TURN_LEFT:
            return x, y, (yaw + self.turn) % (2 * math.pi)
        if action == TURN_RIGHT:
            return x, y, (yaw - self.turn) % (2 * math.pi)
        nx = x + self.step_length * math.cos(yaw)
        ny = y + self.step_length * math.sin(yaw)
        if self.free(nx, ny):
            return nx, ny, yaw
        if self.free(nx, y):
            return nx, y, yaw
        if self.free(x, ny):
            return x, ny, yaw
        return x, y, yaw
