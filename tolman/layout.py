"""Maze layouts as data: text grids parsed into a :class:`Layout`.

A layout file is a rectangle of characters, one grid cell each, with ``;`` comment lines. Row 0 of the
file is the **north** edge of the world. World coordinates are metres with +x east, +y north and the
origin at the south-west corner of the grid, so cell ``(row, col)`` spans
``x ∈ [col·s, (col+1)·s]`` and ``y ∈ [(H-1-row)·s, (H-row)·s]`` for cell size ``s``.

Legend (see :data:`LEGEND`): ``#`` wall, ``.`` floor, ``S`` spawn cell, ``0``-``9`` goal cells,
``G`` goal zone, ``C`` curtain (a visual-only panel the agent walks through), and ``a``-``z`` *labelled*
floor: open floor everywhere (geometry, motion, the top-down map) whose letters a maze gives a meaning of its own
(a route's first cell, a blind alley, a block site; :meth:`Layout.with_walls` closes such cells).
"""

from __future__ import annotations

import hashlib
from collections import deque
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

WALL = "#"
FLOOR = "."
SPAWN = "S"
GOAL_ZONE = "G"
CURTAIN = "C"
GOAL_DIGITS = "0123456789"
#: Labelled floor cells: floor to the engine, named by the maze that uses them (its docstring says how).
LABELS = "abcdefghijklmnopqrstuvwxyz"

LEGEND: dict[str, str] = {
    WALL: "wall",
    FLOOR: "floor",
    SPAWN: "spawn cell / spawn zone",
    GOAL_ZONE: "goal zone",
    CURTAIN: "curtain (visual only, no collision)",
    **{d: f"goal {d}" for d in GOAL_DIGITS},
    **{a: f"labelled floor {a}" for a in LABELS},
}


@dataclass(frozen=True)
class Layout:
    """A parsed maze grid. Immutable; envs share one instance per file."""

    name: str
    rows: tuple[str, ...]
    cell_size: float = 1.0
    hash: str = field(default="", compare=False)

    @property
    def height(self) -> int:
        return len(self.rows)

    @property
    def width(self) -> int:
        return len(self.rows[0])

    @property
    def extent(self) -> tuple[float, float]:
        """World size (x, y) in metres."""
        return self.width * self.cell_size, self.height * self.cell_size

    def wall_mask(self) -> np.ndarray:
        """Boolean (H, W) array, True where the cell is a wall; row 0 is north."""
        return np.array([[c == WALL for c in row] for row in self.rows], dtype=bool)

    def cells(self, chars: str) -> list[tuple[int, int]]:
        """(row, col) of every cell whose character is in ``chars``, in reading order."""
        return [(r, c) for r, row in enumerate(self.rows) for c, ch in enumerate(row) if ch in chars]

    def cell_center(self, row: int, col: int) -> tuple[float, float]:
        s = self.cell_size
        return (col + 0.5) * s, (self.height - 1 - row + 0.5) * s

    def world_to_cell(self, x: float, y: float) -> tuple[int, int]:
        s = self.cell_size
        return self.height - 1 - int(np.floor(y / s)), int(np.floor(x / s))

    def with_walls(self, chars: str) -> Layout:
        """A copy with every cell whose character is in ``chars`` turned into wall (a block, a closed arm),
        parsed and hashed anew, so ``info["layout_hash"]`` tells the variants apart.

        :raises ValueError: a goal or spawn cell becomes unreachable (the message names the variant).
        """
        if not chars or not set(chars) <= set(LABELS):
            raise ValueError(f"with_walls: chars must be labelled-floor letters a-z, got {chars!r}")
        rows = ["".join(WALL if ch in chars else ch for ch in row) for row in self.rows]
        return parse_layout("\n".join(rows), source=f"{self.name} with {chars!r} walled", cell_size=self.cell_size)

    def goal_indices(self) -> list[int]:
        return sorted({int(ch) for row in self.rows for ch in row if ch in GOAL_DIGITS})

    def goal_center(self, index: int) -> tuple[float, float]:
        """Centroid of the cells labelled ``index``: the goal point that distances are measured to."""
        cells = self.cells(str(index))
        if not cells:
            raise ValueError(f"layout {self.name!r} has no goal {index}")
        pts = np.array([self.cell_center(r, c) for r, c in cells])
        return float(pts[:, 0].mean()), float(pts[:, 1].mean())


def curtain_axis(layout: Layout, row: int, col: int) -> str:
    """``"x"`` if the panel through this curtain cell spans east-west, else ``"y"``.

    A run of curtain cells spans across the corridor, so a horizontal neighbour curtain means an east-west
    panel; an isolated curtain spans between its two walls.
    """
    rows = layout.rows
    if rows[row][col - 1] == CURTAIN or rows[row][col + 1] == CURTAIN:
        return "x"
    if rows[row - 1][col] == CURTAIN or rows[row + 1][col] == CURTAIN:
        return "y"
    return "x" if rows[row][col - 1] == WALL and rows[row][col + 1] == WALL else "y"


def _reachable(rows: tuple[str, ...], start: tuple[int, int]) -> np.ndarray:
    """4-connected flood fill over non-wall cells."""
    h, w = len(rows), len(rows[0])
    seen = np.zeros((h, w), dtype=bool)
    queue = deque([start])
    seen[start] = True
    while queue:
        r, c = queue.popleft()
        for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            rr, cc = r + dr, c + dc
            if 0 <= rr < h and 0 <= cc < w and not seen[rr, cc] and rows[rr][cc] != WALL:
                seen[rr, cc] = True
                queue.append((rr, cc))
    return seen


def parse_layout(text: str, source: str = "<string>", cell_size: float = 1.0) -> Layout:
    """Parse layout text; errors are ``ValueError`` naming ``source`` and the 1-based line."""
    rows: list[str] = []
    line_numbers: list[int] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.rstrip()
        if not line or line.lstrip().startswith(";"):
            continue
        for col, ch in enumerate(line):
            if ch not in LEGEND:
                raise ValueError(
                    f"{source}, line {lineno}, column {col + 1}: unknown layout character {ch!r} "
                    f"(known: {''.join(LEGEND)})"
                )
        if rows and len(line) != len(rows[0]):
            raise ValueError(
                f"{source}, line {lineno}: row has {len(line)} cells, expected {len(rows[0])} (rows must "
                "form a rectangle)"
            )
        rows.append(line)
        line_numbers.append(lineno)
    if len(rows) < 3:
        raise ValueError(f"{source}: a layout needs at least 3 rows, found {len(rows)}")
    if not cell_size > 0:
        raise ValueError(f"cell_size must be > 0, got {cell_size}")
    grid = tuple(rows)
    for r, row in enumerate(grid):
        edge = r in (0, len(grid) - 1)
        if (edge and set(row) != {WALL}) or row[0] != WALL or row[-1] != WALL:
            raise ValueError(f"{source}, line {line_numbers[r]}: the layout must be enclosed by walls")
    spawns = [(r, c) for r, row in enumerate(grid) for c, ch in enumerate(row) if ch == SPAWN]
    if not spawns:
        raise ValueError(f"{source}: the layout has no spawn cell {SPAWN!r}")
    seen = _reachable(grid, spawns[0])
    for r, row in enumerate(grid):
        for c, ch in enumerate(row):
            if ch != WALL and not seen[r, c] and (ch in GOAL_DIGITS or ch in (GOAL_ZONE, SPAWN)):
                raise ValueError(
                    f"{source}, line {line_numbers[r]}, column {c + 1}: {LEGEND[ch]} is unreachable from "
                    "the spawn"
                )
    digest = hashlib.sha256(("\n".join(grid) + f"\n{cell_size!r}").encode()).hexdigest()[:16]
    return Layout(name=source, rows=grid, cell_size=cell_size, hash=digest)


_LAYOUT_DIR = "layouts"


def load_layout(name: str | Path, cell_size: float = 1.0) -> Layout:
    """Load a packaged layout by name (``"cross"``) or any layout file by path."""
    path = Path(name)
    # A packaged name must not be shadowed by a folder of that name in the working directory: only files count.
    if path.suffix == ".txt" or path.is_file():
        if not path.is_file():
            raise ValueError(f"layout: file {str(path)!r} does not exist")
        return parse_layout(path.read_text(), source=str(path), cell_size=cell_size)
    resource = resources.files("tolman.mazes").joinpath(_LAYOUT_DIR, f"{name}.txt")
    if not resource.is_file():
        known = sorted(p.name[:-4] for p in resources.files("tolman.mazes").joinpath(_LAYOUT_DIR).iterdir())
        raise ValueError(f"layout: unknown layout {str(name)!r} (packaged: {', '.join(known)})")
    return parse_layout(resource.read_text(), source=f"{name}.txt", cell_size=cell_size)
