"""Triangle meshes for the static maze and the movable objects.

Everything static (floor, walls, curtains) becomes **one** mesh that samples one texture atlas: TinyRenderer
pays a fixed cost per body, so one body renders ~1.6x faster than a body per box. Only wall faces that
border an open cell are emitted, and every quad covers at most one cell, because TinyRenderer rasterizes
each triangle's screen bounding box: small triangles near the camera keep that box tight.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from tolman.layout import CURTAIN, WALL, Layout, curtain_axis

if TYPE_CHECKING:
    from tolman.regions import RegionMap

UVRect = tuple[float, float, float, float]  # (u0, v0, u1, v1), v measured from the top of the atlas
Vec3 = tuple[float, float, float]


@dataclass
class MeshData:
    """Vertex arrays in the form ``createVisualShape(GEOM_MESH, ...)`` takes."""

    vertices: list[Vec3] = field(default_factory=list)
    normals: list[Vec3] = field(default_factory=list)
    uvs: list[tuple[float, float]] = field(default_factory=list)
    indices: list[int] = field(default_factory=list)

    def quad(self, corners: Sequence[Vec3], normal: Vec3, uv: UVRect, split: int = 1) -> None:
        """Add a quad given bottom-left, bottom-right, top-right, top-left as seen from the front.

        TinyRenderer culls back faces, so the winding is checked against ``normal``. ``split`` cuts the quad
        into split×split pieces: TinyRenderer visits every pixel of a triangle's bounding box, so smaller
        pieces waste fewer visits when the quad is close to the camera.
        """
        p = np.asarray(corners, dtype=float)
        if np.dot(np.cross(p[1] - p[0], p[2] - p[0]), normal) < 0:
            raise ValueError("quad corners are not counter-clockwise about the normal")
        u0, v0, u1, v1 = uv
        if split > 1:
            ex, ey = (p[1] - p[0]) / split, (p[3] - p[0]) / split
            du, dv = (u1 - u0) / split, (v1 - v0) / split
            for i in range(split):
                for j in range(split):
                    q = p[0] + i * ex + j * ey
                    sub = (u0 + i * du, v1 - (j + 1) * dv, u0 + (i + 1) * du, v1 - j * dv)
                    self.quad([tuple(q), tuple(q + ex), tuple(q + ex + ey), tuple(q + ey)], normal, sub)
            return
        base = len(self.vertices)
        self.vertices.extend(tuple(map(float, c)) for c in corners)  # type: ignore[misc]
        self.normals.extend([normal] * 4)
        # Image v grows downwards while quads grow upwards: the top corners take v0.
        self.uvs.extend([(u0, 1.0 - v1), (u1, 1.0 - v1), (u1, 1.0 - v0), (u0, 1.0 - v0)])
        self.indices.extend([base, base + 1, base + 2, base, base + 2, base + 3])

    def extend(self, other: MeshData, offset: Vec3 = (0.0, 0.0, 0.0)) -> None:
        base = len(self.vertices)
        ox, oy, oz = offset
        self.vertices.extend((x + ox, y + oy, z + oz) for x, y, z in other.vertices)
        self.normals.extend(other.normals)
        self.uvs.extend(other.uvs)
        self.indices.extend(i + base for i in other.indices)


# For the 4 faces of a wall cell: (d_col, d_row) of the open neighbour it faces, and its outward normal.
_SIDES = (
    ((0, -1), (0.0, 1.0, 0.0)),
    ((0, 1), (0.0, -1.0, 0.0)),
    ((-1, 0), (-1.0, 0.0, 0.0)),
    ((1, 0), (1.0, 0.0, 0.0)),
)


def _face_endpoints(x0: float, y0: float, s: float, side: int) -> tuple[tuple[float, float], tuple[float, float]]:
    """Bottom edge (left, right as seen from the front) of face ``side`` of the wall cell at (x0, y0)."""
    n = _SIDES[side][1]
    if n[1] > 0:  # north face, seen from the north: west is on the right
        return (x0 + s, y0 + s), (x0, y0 + s)
    if n[1] < 0:
        return (x0, y0), (x0 + s, y0)
    if n[0] < 0:
        return (x0, y0 + s), (x0, y0)
    return (x0 + s, y0), (x0 + s, y0 + s)


def _wall_face(mesh: MeshData, x0: float, y0: float, s: float, side: int, z0: float, z1: float, uv: UVRect,
               split: int) -> None:
    """One face of the wall cell with south-west corner (x0, y0), from height z0 to z1."""
    a, b = _face_endpoints(x0, y0, s, side)
    mesh.quad([(a[0], a[1], z0), (b[0], b[1], z0), (b[0], b[1], z1), (a[0], a[1], z1)], _SIDES[side][1], uv, split)


def sub_uv(uv: UVRect, fx0: float, fx1: float, fy0: float = 0.0, fy1: float = 1.0) -> UVRect:
    """The part of tile ``uv`` between fractions ``fx0..fx1`` across and ``fy0..fy1`` up (from the bottom)."""
    u0, v0, u1, v1 = uv
    du, dv = u1 - u0, v1 - v0
    return (u0 + fx0 * du, v1 - fy1 * dv, u0 + fx1 * du, v1 - fy0 * dv)


def static_maze_mesh(
    layout: Layout,
    wall_height: float,
    floor_uv: Callable[[str], UVRect],
    wall_uv: UVRect,
    curtain_uv: UVRect | None = None,
    curtain_height: float | None = None,
    split: int = 1,
) -> MeshData:
    """Floor, walls and curtains of ``layout`` as one mesh.

    ``floor_uv`` maps a cell character to its floor tile, so zones are just differently textured floor.
    Walls are split into cell-sized quads vertically too, so texels stay square.
    """
    s = layout.cell_size
    mesh = MeshData()
    h, w = layout.height, layout.width
    n_bands = max(1, int(np.ceil(wall_height / s - 1e-9)))
    bands = np.linspace(0.0, wall_height, n_bands + 1)
    for r, row in enumerate(layout.rows):
        for c, ch in enumerate(row):
            x0, y0 = c * s, (h - 1 - r) * s
            if ch != WALL:
                mesh.quad([(x0, y0, 0.0), (x0 + s, y0, 0.0), (x0 + s, y0 + s, 0.0), (x0, y0 + s, 0.0)],
                          (0.0, 0.0, 1.0), floor_uv(ch), split)
                if ch == CURTAIN and curtain_uv is not None:
                    _curtain_panel(mesh, layout, r, c, curtain_height or wall_height, curtain_uv)
                continue
            for side, ((dc, dr), _) in enumerate(_SIDES):
                rr, cc = r + dr, c + dc
                if 0 <= rr < h and 0 <= cc < w and layout.rows[rr][cc] != WALL:
                    for z0, z1 in zip(bands[:-1], bands[1:], strict=True):
                        _wall_face(mesh, x0, y0, s, side, float(z0), float(z1), wall_uv, split)
    return mesh


def _curtain_faces(layout: Layout, r: int, c: int, height: float) -> tuple[list[Vec3], Vec3]:
    """Front face corners and normal of the panel through curtain cell (r, c); the front faces south
    (east-west panels) or west (north-south panels), the back is the reverse."""
    s = layout.cell_size
    cx, cy = layout.cell_center(r, c)
    if curtain_axis(layout, r, c) == "x":
        a, b, n = (cx - s / 2, cy), (cx + s / 2, cy), (0.0, -1.0, 0.0)
    else:
        a, b, n = (cx, cy + s / 2), (cx, cy - s / 2), (-1.0, 0.0, 0.0)
    return [(a[0], a[1], 0.0), (b[0], b[1], 0.0), (b[0], b[1], height), (a[0], a[1], height)], n


def _curtain_panel(mesh: MeshData, layout: Layout, r: int, c: int, height: float, uv: UVRect,
                   side: int | None = None) -> None:
    """A two-sided panel through the cell centre (visible from both sides despite back-face culling);
    ``side`` 0 or 1 emits only the front or the back."""
    front, n = _curtain_faces(layout, r, c, height)
    if side in (None, 0):
        mesh.quad(front, n, uv)
    if side in (None, 1):
        mesh.quad([front[1], front[0], front[3], front[2]], (-n[0], -n[1], -n[2]), uv)


def box_mesh(sx: float, sy: float, sz: float, uv: UVRect) -> MeshData:
    """Axis-aligned box centred on the origin in x, y and resting on z = 0."""
    hx, hy = sx / 2, sy / 2
    m = MeshData()
    m.quad([(-hx, -hy, 0), (hx, -hy, 0), (hx, -hy, sz), (-hx, -hy, sz)], (0.0, -1.0, 0.0), uv)
    m.quad([(hx, hy, 0), (-hx, hy, 0), (-hx, hy, sz), (hx, hy, sz)], (0.0, 1.0, 0.0), uv)
    m.quad([(-hx, hy, 0), (-hx, -hy, 0), (-hx, -hy, sz), (-hx, hy, sz)], (-1.0, 0.0, 0.0), uv)
    m.quad([(hx, -hy, 0), (hx, hy, 0), (hx, hy, sz), (hx, -hy, sz)], (1.0, 0.0, 0.0), uv)
    m.quad([(-hx, -hy, sz), (hx, -hy, sz), (hx, hy, sz), (-hx, hy, sz)], (0.0, 0.0, 1.0), uv)
    return m


def cylinder_mesh(radius: float, height: float, uv: UVRect, segments: int = 8) -> MeshData:
    """Low-poly upright cylinder: 8 sides look round at these resolutions and cost 24 triangles."""
    m = MeshData()
    u0, v0, u1, v1 = uv
    ang = np.linspace(0.0, 2 * np.pi, segments + 1)
    for a0, a1 in zip(ang[:-1], ang[1:], strict=True):
        p0 = (radius * np.cos(a0), radius * np.sin(a0))
        p1 = (radius * np.cos(a1), radius * np.sin(a1))
        mid = (a0 + a1) / 2
        n = (float(np.cos(mid)), float(np.sin(mid)), 0.0)
        m.quad([(*p0, 0.0), (*p1, 0.0), (*p1, height), (*p0, height)], n, uv)
        _add_triangle(m, [(0.0, 0.0, height), (*p0, height), (*p1, height)], (0.0, 0.0, 1.0), (u0, v0, u1, v1))
    return m


def sphere_mesh(radius: float, uv: UVRect, rings: int = 5, segments: int = 8, z0: float | None = None) -> MeshData:
    """Low-poly UV sphere resting on z = 0 (or centred at height ``z0``)."""
    m = MeshData()
    cz = radius if z0 is None else z0
    u0, v0, u1, v1 = uv
    theta = np.linspace(0.0, np.pi, rings + 1)
    phi = np.linspace(0.0, 2 * np.pi, segments + 1)

    def pt(t: float, p: float) -> Vec3:
        return (radius * np.sin(t) * np.cos(p), radius * np.sin(t) * np.sin(p), cz + radius * np.cos(t))

    for i in range(rings):
        for j in range(segments):
            a, b = pt(theta[i + 1], phi[j]), pt(theta[i + 1], phi[j + 1])
            c, d = pt(theta[i], phi[j + 1]), pt(theta[i], phi[j])
            tm, pm = (theta[i] + theta[i + 1]) / 2, (phi[j] + phi[j + 1]) / 2
            n = (float(np.sin(tm) * np.cos(pm)), float(np.sin(tm) * np.sin(pm)), float(np.cos(tm)))
            _add_triangle(m, [a, b, c], n, (u0, v0, u1, v1))
            _add_triangle(m, [a, c, d], n, (u0, v0, u1, v1))
    return m


def _add_triangle(m: MeshData, pts: Sequence[Vec3], normal: Vec3, uv: UVRect) -> None:
    p = np.asarray(pts, dtype=float)
    if np.linalg.norm(np.cross(p[1] - p[0], p[2] - p[0])) < 1e-12:
        return  # degenerate triangles at sphere poles
    if np.dot(np.cross(p[1] - p[0], p[2] - p[0]), normal) < 0:
        pts = [pts[0], pts[2], pts[1]]
    u0, v0, u1, v1 = uv
    base = len(m.vertices)
    m.vertices.extend(tuple(map(float, q)) for q in pts)  # type: ignore[misc]
    m.normals.extend([normal] * 3)
    m.uvs.extend([(u0, 1 - v1), (u1, 1 - v1), ((u0 + u1) / 2, 1 - v0)])
    m.indices.extend([base, base + 1, base + 2])


def skull_mesh(size: float, uv_face: UVRect, uv_bone: UVRect) -> MeshData:
    """A skull-like shape: a low-poly cranium over a jaw block whose front face carries the eye tile."""
    m = sphere_mesh(size * 0.42, uv_bone, z0=size * 0.6)
    jaw = box_mesh(size * 0.6, size * 0.55, size * 0.42, uv_bone)
    m.extend(jaw, offset=(0.0, 0.0, size * 0.08))
    h = size * 0.42
    # The face plate sits just proud of the jaw's +x face so the eyes point where the skull "looks".
    x = size * 0.3 + 0.005
    m.quad([(x, -h / 1.6, size * 0.3), (x, h / 1.6, size * 0.3), (x, h / 1.6, size * 0.85), (x, -h / 1.6, size * 0.85)],
           (1.0, 0.0, 0.0), uv_face)
    return m


def card_mesh(width: float, height: float, thickness: float, lift: float, uv: UVRect) -> MeshData:
    """A flat upright card (a keycard-like panel) on a short stand."""
    m = box_mesh(thickness, width, height, uv)
    stand = box_mesh(thickness * 2, thickness * 2, lift, uv)
    out = MeshData()
    out.extend(stand)
    out.extend(m, offset=(0.0, 0.0, lift))
    return out


#: Which edge of the open neighbour each wall face of ``_SIDES`` lies on.
_NEIGHBOUR_EDGE = ("s", "n", "e", "w")


def region_meshes(
    layout: Layout,
    regions: RegionMap,
    wall_height: float,
    floor_uv: Callable[[str], UVRect],
    wall_uv: UVRect,
    curtain_uv: UVRect | None = None,
) -> list[MeshData]:
    """The static maze of :func:`static_maze_mesh`, cut into one mesh per occlusion region.

    Half curtain cells get half floor quads and half wall faces (with the matching half of the texture), and
    each side of a panel goes to the region it faces, so each region's body holds exactly what can be seen
    from inside it.
    """
    s = layout.cell_size
    h, w = layout.height, layout.width
    meshes = [MeshData() for _ in range(regions.n_regions)]
    for p in regions.pieces:
        x0, y0, x1, y1 = p.rect
        cx0, cy0 = p.col * s, (h - 1 - p.row) * s
        uv = sub_uv(floor_uv(layout.rows[p.row][p.col]), (x0 - cx0) / s, (x1 - cx0) / s, (y0 - cy0) / s,
                    (y1 - cy0) / s)
        meshes[p.region].quad([(x0, y0, 0.0), (x1, y0, 0.0), (x1, y1, 0.0), (x0, y1, 0.0)], (0.0, 0.0, 1.0), uv)
        if p.half >= 0 and curtain_uv is not None:
            _curtain_panel(meshes[p.region], layout, p.row, p.col, wall_height, curtain_uv, side=p.half)
    n_bands = max(1, int(np.ceil(wall_height / s - 1e-9)))
    bands = np.linspace(0.0, wall_height, n_bands + 1)
    for r, row in enumerate(layout.rows):
        for c, ch in enumerate(row):
            if ch != WALL:
                continue
            x0, y0 = c * s, (h - 1 - r) * s
            for side, ((dc, dr), normal) in enumerate(_SIDES):
                rr, cc = r + dr, c + dc
                if not (0 <= rr < h and 0 <= cc < w) or layout.rows[rr][cc] == WALL:
                    continue
                a, b = _face_endpoints(x0, y0, s, side)
                axis = 0 if a[1] == b[1] else 1  # the face runs along x or along y
                for p in regions.pieces_touching(rr, cc, _NEIGHBOUR_EDGE[side]):
                    lo, hi = p.rect[axis], p.rect[axis + 2]
                    f0, f1 = sorted(((lo - a[axis]) / (b[axis] - a[axis]), (hi - a[axis]) / (b[axis] - a[axis])))
                    pa = (a[0] + f0 * (b[0] - a[0]), a[1] + f0 * (b[1] - a[1]))
                    pb = (a[0] + f1 * (b[0] - a[0]), a[1] + f1 * (b[1] - a[1]))
                    for z0, z1 in zip(bands[:-1], bands[1:], strict=True):
                        z0, z1 = float(z0), float(z1)
                        meshes[p.region].quad([(pa[0], pa[1], z0), (pb[0], pb[1], z0), (pb[0], pb[1], z1),
                                               (pa[0], pa[1], z1)], normal, sub_uv(wall_uv, f0, f1))
    return meshes
