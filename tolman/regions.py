"""Occlusion regions: the open space of a layout cut by its curtains.

A curtain run spans its corridor from wall to wall and from the floor to the top of the walls, and the camera
sits below the wall tops, so nothing behind a curtain can ever be seen from in front of it. Cutting the open
space along the curtain panels therefore gives *regions* with an exact visibility rule: from a point strictly
inside region R only R's geometry can show. The env renders each region as its own body and hides the others
(TinyRenderer skips zero-alpha shapes), which removes the overdraw of everything behind the curtains without
changing a single pixel (tested against rendering all regions).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tolman.layout import CURTAIN, WALL, Layout, curtain_axis

Rect = tuple[float, float, float, float]  # x0, y0, x1, y1 in world metres


@dataclass(frozen=True)
class Piece:
    """One open cell, or one half of a curtain cell, and the region it belongs to."""

    row: int
    col: int
    half: int  # -1 for a whole cell; 0 = south/west of the panel, 1 = north/east
    rect: Rect
    region: int


class RegionMap:
    """Pieces of every open cell, labelled by connected region (curtain panels are the only cuts)."""

    def __init__(self, layout: Layout) -> None:
        self.layout = layout
        s, h = layout.cell_size, layout.height
        pieces: list[tuple[int, int, int, Rect]] = []
        self._axis: dict[tuple[int, int], str] = {}
        for r, row in enumerate(layout.rows):
            for c, ch in enumerate(row):
                if ch == WALL:
                    continue
                x0, y0 = c * s, (h - 1 - r) * s
                if ch != CURTAIN:
                    pieces.append((r, c, -1, (x0, y0, x0 + s, y0 + s)))
                    continue
                axis = curtain_axis(layout, r, c)
                self._axis[(r, c)] = axis
                if axis == "x":  # panel along y = cell centre: south and north halves
                    pieces += [(r, c, 0, (x0, y0, x0 + s, y0 + s / 2)), (r, c, 1, (x0, y0 + s / 2, x0 + s, y0 + s))]
                else:
                    pieces += [(r, c, 0, (x0, y0, x0 + s / 2, y0 + s)), (r, c, 1, (x0 + s / 2, y0, x0 + s, y0 + s))]
        labels = _connected_labels([p[3] for p in pieces], [(p[0], p[1]) for p in pieces])
        self.pieces = [Piece(r, c, half, rect, lab) for (r, c, half, rect), lab in zip(pieces, labels, strict=True)]
        self.n_regions = max(labels) + 1 if labels else 0
        self._by_cell: dict[tuple[int, int], list[Piece]] = {}
        for p in self.pieces:
            self._by_cell.setdefault((p.row, p.col), []).append(p)

    def regions_at(self, x: float, y: float, margin: float) -> frozenset[int]:
        """Regions whose geometry can be seen from an eye at (x, y).

        Within ``margin`` of a panel both sides count: the near clipping plane can cut the panel away there.
        """
        r, c = self.layout.world_to_cell(x, y)
        pieces = self._by_cell.get((r, c))
        if not pieces:  # inside a wall (never reached by the motion model): show everything
            return frozenset(range(self.n_regions))
        if len(pieces) == 1:
            return frozenset((pieces[0].region,))
        cx, cy = self.layout.cell_center(r, c)
        offset = (y - cy) if self._axis[(r, c)] == "x" else (x - cx)
        if abs(offset) <= margin:
            return frozenset(p.region for p in pieces)
        return frozenset((pieces[int(offset > 0)].region,))

    def pieces_touching(self, row: int, col: int, side: str) -> list[Piece]:
        """Pieces of open cell (row, col) that touch its ``side`` edge ("n", "s", "w" or "e")."""
        out = []
        for p in self._by_cell.get((row, col), []):
            x0, y0, x1, y1 = p.rect
            cx0, cy0 = col * self.layout.cell_size, (self.layout.height - 1 - row) * self.layout.cell_size
            cx1, cy1 = cx0 + self.layout.cell_size, cy0 + self.layout.cell_size
            edge = {"n": y1 == cy1, "s": y0 == cy0, "w": x0 == cx0, "e": x1 == cx1}[side]
            if edge:
                out.append(p)
        return out


def _connected_labels(rects: list[Rect], cells: list[tuple[int, int]]) -> list[int]:
    """Label pieces that share an edge segment of positive length; halves of one cell never connect."""
    n = len(rects)
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    index: dict[tuple[int, int], list[int]] = {}
    for i, cell in enumerate(cells):
        index.setdefault(cell, []).append(i)
    for i, (r, c) in enumerate(cells):
        for nb in ((r, c + 1), (r + 1, c)):  # each neighbouring cell pair once
            for j in index.get(nb, []):
                if _share_edge(rects[i], rects[j]):
                    parent[find(i)] = find(j)
    roots: dict[int, int] = {}
    return [roots.setdefault(find(i), len(roots)) for i in range(n)]


def _share_edge(a: Rect, b: Rect) -> bool:
    ax0, ay0, ax1, ay1 = a
    bx0, by0, bx1, by1 = b
    if np.isclose(ax1, bx0) or np.isclose(bx1, ax0):
        return min(ay1, by1) - max(ay0, by0) > 1e-9
    if np.isclose(ay1, by0) or np.isclose(by1, ay0):
        return min(ax1, bx1) - max(ax0, bx0) > 1e-9
    return False
