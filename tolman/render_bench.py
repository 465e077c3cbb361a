"""``tolman bench render``: where one TinyRenderer frame's time goes, and alternatives to today's render path.

Every row renders the same poses (a seeded random walk of the env) in one process, interleaved with the
baseline (baseline, A, B, ..., baseline, A, B, ... over ``--repeats`` passes), and reports the median time per
frame as a ratio to the baseline's: ``speedup > 1`` is faster. Rows:

* ``baseline``: the env's own camera (``_camera``: occlusion culling, then ``World.render``); ``control:baseline``
  is the same again, so its distance from 1 shows the run's noise.
* ``profile:*``: the same poses with part of the work removed, so ``1 - 1/speedup`` is that part's share:
  ``1x1`` (fixed cost + vertex work: every triangle is still transformed, almost nothing rasterised),
  ``no_geometry`` (fixed and per-pixel cost of clearing, flipping and copying the buffers, no triangle at all),
  ``all_regions`` (culling off: the vertex and raster work culling saves).
* ``order:*``: the static meshes with their triangles in another order, drawn instead of the env's (TinyRenderer
  tests depth before it shades, so near-first order shades fewer hidden pixels; the env draws them as the mesh
  builders emit them, cell by cell, floor and walls mixed): ``walls_first`` (walls and curtains, then the
  floor); ``sorted8`` (eight copies of each region
  mesh, triangles sorted front to back along one of eight headings; each frame draws the copy nearest its yaw).
* ``tess:split2``: every quad cut into 2×2 (more, smaller triangles), walls first.
* ``texture:half_atlas``: the atlas downsampled 2× (changes pixels; only measured).
* ``python:numpy_view``: the view matrix built in Python instead of ``computeViewMatrix``.
* ``multi:4_envs``: four envs of the same id rendering the poses in turn (one process, back to back).

``pixel_identical`` says whether every frame (RGBA and depth buffer) equalled the baseline's (``-`` for rows
that draw something else on purpose).
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

from tolman.geometry import MeshData
from tolman.registry import check_ids
from tolman.validation import positive_int
from tolman.world import _EYE_NUDGE, pb

ALTERNATIVES: tuple[str, ...] = (
    "control:baseline", "profile:1x1", "profile:no_geometry", "profile:all_regions", "order:walls_first",
    "order:sorted8",
    "tess:split2", "texture:half_atlas", "python:numpy_view", "multi:4_envs",
)
#: Rows whose frames must equal the baseline's to be adoptable (the others draw something else on purpose).
_SAME_PICTURE = {"control:baseline", "order:walls_first", "order:sorted8", "tess:split2", "python:numpy_view",
                 "multi:4_envs"}


@dataclass
class RenderRow:
    env_id: str
    obs: str
    alternative: str
    poses: int
    repeats: int
    us_per_frame: float
    frames_per_s: float
    speedup: float
    pixel_identical: bool | None


# ------------------------------------------------------------------------------------------ meshes
def triangles(mesh: MeshData) -> np.ndarray:
    return np.asarray(mesh.indices, dtype=np.int64).reshape(-1, 3)


def reorder(mesh: MeshData, order: np.ndarray) -> MeshData:
    """``mesh`` with its triangles drawn in ``order`` (vertices untouched)."""
    tris = triangles(mesh)[order]
    return MeshData(list(mesh.vertices), list(mesh.normals), list(mesh.uvs), [int(i) for i in tris.ravel()])


def sorted_along(mesh: MeshData, yaw: float) -> MeshData:
    """Triangles sorted by their centroid's coordinate along heading ``yaw``: front to back for any eye looking
    that way (whatever lies behind the eye comes first and is clipped away)."""
    v = np.asarray(mesh.vertices, dtype=float)
    centroid = v[triangles(mesh)].mean(axis=1)
    key = centroid[:, 0] * math.cos(yaw) + centroid[:, 1] * math.sin(yaw)
    return reorder(mesh, np.argsort(key, kind="stable"))


def upright_first(mesh: MeshData) -> MeshData:
    """Upright triangles (walls, curtains) first, then the floor-facing ones, each group in its old order."""
    tris = triangles(mesh)
    nz = np.asarray(mesh.normals, dtype=float)[tris[:, 0], 2]
    return reorder(mesh, np.argsort(nz > 0.5, kind="stable"))


def split_quads(mesh: MeshData, split: int = 2) -> MeshData:
    """Every quad of ``mesh`` (4 vertices, 2 triangles, as :meth:`MeshData.quad` emits) cut into split×split."""
    out = MeshData()
    for q in range(0, len(mesh.vertices), 4):
        corners = mesh.vertices[q:q + 4]
        uvs = mesh.uvs[q:q + 4]
        rect = (uvs[0][0], 1.0 - uvs[3][1], uvs[1][0], 1.0 - uvs[0][1])
        out.quad(corners, mesh.normals[q], rect, split)
    return out


# ------------------------------------------------------------------------------------------- views
def view_matrix(eye: Sequence[float], yaw: float) -> list[float]:
    """``computeViewMatrix(eye, eye + (cos yaw, sin yaw, 0), +z)`` in Python (column-major, as PyBullet's)."""
    f = (math.cos(yaw), math.sin(yaw), 0.0)
    s = (f[1], -f[0], 0.0)  # f x up, up = +z (already unit length)
    u = (s[1] * f[2] - s[2] * f[1], s[2] * f[0] - s[0] * f[2], s[0] * f[1] - s[1] * f[0])
    ex, ey, ez = eye
    return [s[0], u[0], -f[0], 0.0, s[1], u[1], -f[1], 0.0, s[2], u[2], -f[2], 0.0,
            -(s[0] * ex + s[1] * ey + s[2] * ez), -(u[0] * ex + u[1] * ey + u[2] * ez),
            f[0] * ex + f[1] * ey + f[2] * ez, 1.0]


class _Bodies:
    """A set of extra static bodies of one env, shown per frame by a chooser; the env's own are hidden."""

    def __init__(self, base, meshes: Sequence[Sequence[MeshData]], texture: int,
                 choose: Callable[[float, float, float, frozenset[int]], list[tuple[int, int]]],
                 size: tuple[int, int]) -> None:
        self.base = base
        self.size = size
        world = base.world
        self.bodies = [[world.add_mesh(m, texture, position=(0.0, 0.0, 0.0)) for m in variants]
                       for variants in meshes]
        for variants in self.bodies:
            for b in variants:
                world.hide(b)
        self.choose = choose
        self.shown: set[int] = set()

    def frame(self, x: float, y: float, yaw: float):
        base = self.base
        w, h = self.size
        regions = _visible(base, x, y)
        want = {self.bodies[r][k] for r, k in self.choose(x, y, yaw, regions)}
        for b in self.shown - want:
            base.world.hide(b)
        for b in want - self.shown:
            base.world.show(b)
        self.shown = want
        return base.world.render((x, y, base.eye_height), yaw, w, h, base.fov_degrees, base.near, base.far)

    def park(self) -> None:
        for b in self.shown:
            self.base.world.hide(b)
        self.shown = set()


def _visible(base, x: float, y: float) -> frozenset[int]:
    if base.regions is None:
        return frozenset((0,))
    return base.regions.regions_at(x, y, margin=base._CLIP_MARGIN)


def _static_meshes(base) -> list[MeshData]:
    """The env's static meshes, rebuilt exactly as ``TolmanEnv.__init__`` builds them."""
    from tolman.geometry import region_meshes, static_maze_mesh

    atlas = base.atlases[0]
    floor_uv = lambda ch: atlas.uv_rect(base._floor_tile(ch))  # noqa: E731
    curtain_uv = atlas.uv_rect("curtain") if "curtain" in atlas.names else None
    if base.regions is None:
        return [static_maze_mesh(base.layout, base.wall_height, floor_uv=floor_uv, wall_uv=atlas.uv_rect("wall"),
                                 curtain_uv=curtain_uv)]
    return region_meshes(base.layout, base.regions, base.wall_height, floor_uv, atlas.uv_rect("wall"), curtain_uv)


def _sector(yaw: float, n: int) -> int:
    return round((yaw % (2 * math.pi)) / (2 * math.pi / n)) % n


# ---------------------------------------------------------------------------------------- measuring
def _poses(env: gym.Env, n: int, seed: int) -> list[tuple[float, float, float]]:
    base = env.unwrapped
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = []
    for a in rng.integers(0, 3, size=n):
        _, _, terminated, truncated, _ = env.step(int(a))
        out.append((base._x, base._y, base._yaw))
        if terminated or truncated:
            env.reset()
    return out


def measure_render(env_id: str, size: tuple[int, int], n_poses: int = 100, repeats: int = 11, seed: int = 0,
                   alternatives: Sequence[str] = ALTERNATIVES) -> list[RenderRow]:
    """One row per alternative plus the baseline, interleaved over ``repeats`` passes of the same poses."""
    unknown = [a for a in alternatives if a not in ALTERNATIVES]
    if unknown:
        raise ValueError(f"--alternatives: unknown {', '.join(unknown)}; known: {', '.join(ALTERNATIVES)}")
    kwargs = {"obs_width": size[0], "obs_height": size[1]}
    env = gym.make(env_id, **kwargs)
    extra_envs: list[gym.Env] = []
    tmp = tempfile.TemporaryDirectory()
    try:
        base = env.unwrapped
        poses = _poses(env, n_poses, seed)
        w, h = size
        world = base.world
        n_static = len(base.static_bodies)
        meshes = _static_meshes(base)
        tex = base.textures[0]

        def camera(x: float, y: float, yaw: float):
            base._x, base._y, base._yaw = x, y, yaw
            return base._camera(w, h)

        def park_static() -> None:
            base._show_regions(frozenset())

        runners: dict[str, tuple[Callable, Callable | None]] = {"baseline": (camera, None)}
        for alt in alternatives:
            if alt == "profile:1x1":
                runners[alt] = ((lambda x, y, yaw: (base._show_regions(_visible(base, x, y)),
                                                    world.render((x, y, base.eye_height), yaw, 1, 1,
                                                                 base.fov_degrees, base.near, base.far))), None)
            elif alt == "profile:no_geometry":
                runners[alt] = ((lambda x, y, yaw: (park_static(), world.render(
                    (x, y, base.eye_height), yaw, w, h, base.fov_degrees, base.near, base.far))), None)
            elif alt == "profile:all_regions":
                every = frozenset(range(n_static))
                runners[alt] = ((lambda x, y, yaw, every=every: (base._show_regions(every), world.render(
                    (x, y, base.eye_height), yaw, w, h, base.fov_degrees, base.near, base.far))), None)
            elif alt == "control:baseline":
                runners[alt] = (camera, None)
            elif alt == "order:walls_first":
                bodies = _Bodies(base, [[upright_first(m)] for m in meshes], tex,
                                 lambda x, y, yaw, regions: [(r, 0) for r in regions], size)
                runners[alt] = (bodies.frame, bodies.park)
            elif alt == "order:sorted8":
                bodies = _Bodies(base, [[sorted_along(m, k * math.pi / 4) for k in range(8)] for m in meshes], tex,
                                 lambda x, y, yaw, regions: [(r, _sector(yaw, 8)) for r in regions], size)
                runners[alt] = (bodies.frame, bodies.park)
            elif alt == "tess:split2":
                bodies = _Bodies(base, [[upright_first(split_quads(m))] for m in meshes], tex,
                                 lambda x, y, yaw, regions: [(r, 0) for r in regions], size)
                runners[alt] = (bodies.frame, bodies.park)
            elif alt == "texture:half_atlas":
                from PIL import Image

                png = Path(tmp.name) / "half_atlas.png"
                img = np.ascontiguousarray(base.atlases[0].image[::2, ::2])
                Image.fromarray(img).save(png)
                bodies = _Bodies(base, [[upright_first(m)] for m in meshes], world.texture(png),
                                 lambda x, y, yaw, regions: [(r, 0) for r in regions], size)
                runners[alt] = (bodies.frame, bodies.park)
            elif alt == "python:numpy_view":
                proj = world.projection(w, h, base.fov_degrees, base.near, base.far)

                def numpy_view(x: float, y: float, yaw: float, proj=proj):
                    base._show_regions(_visible(base, x, y))
                    eye = (x + _EYE_NUDGE[0], y + _EYE_NUDGE[1], base.eye_height)
                    _, _, rgba, depth, _ = world.client.getCameraImage(
                        w, h, view_matrix(eye, yaw), proj, renderer=world.renderer_flag, shadow=0,
                        flags=pb.ER_NO_SEGMENTATION_MASK)
                    return (np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4),
                            np.asarray(depth).reshape(h, w))

                runners[alt] = (numpy_view, None)
            elif alt == "multi:4_envs":
                extra_envs = [gym.make(env_id, **kwargs) for _ in range(3)]
                group = [base] + [e.unwrapped for e in extra_envs]
                for e in extra_envs:
                    e.reset(seed=seed)
                counter = [0]

                def multi(x: float, y: float, yaw: float, group=group, counter=counter):
                    b = group[counter[0] % len(group)]
                    counter[0] += 1
                    b._x, b._y, b._yaw = x, y, yaw
                    return b._camera(w, h)

                runners[alt] = (multi, None)
        for frame, _ in runners.values():  # warm-up: first frames at a size allocate buffers
            for x, y, yaw in poses[:10]:
                frame(x, y, yaw)
        for _, park in runners.values():
            if park is not None:
                park()
        park_static()
        reference = [tuple(np.array(a) for a in camera(*p)) for p in poses]
        names = list(runners)
        times: dict[str, list[float]] = {name: [] for name in names}
        same: dict[str, bool] = {name: True for name in names}
        for rep in range(repeats):
            # Pass 0 checks pixels and is not timed; later passes rotate the order so no row always runs first.
            shift = rep % len(names)
            for name in names[shift:] + names[:shift]:
                frame, park = runners[name]
                check = rep == 0 and name in _SAME_PICTURE
                t0 = time.perf_counter()
                for i, (x, y, yaw) in enumerate(poses):
                    out = frame(x, y, yaw)
                    if check:
                        same[name] &= bool(np.array_equal(out[0], reference[i][0])
                                           and np.array_equal(out[1], reference[i][1]))
                elapsed = time.perf_counter() - t0
                if rep:
                    times[name].append(elapsed)
                if park is not None:
                    park()
                park_static()
    finally:
        env.close()
        for e in extra_envs:
            e.close()
        tmp.cleanup()
    base_t = np.asarray(times["baseline"])
    rows = []
    for name, ts in times.items():
        t = np.asarray(ts)
        # The median of per-pass ratios: each pass is compared with the baseline pass next to it in time.
        rows.append(RenderRow(env_id, f"{w}x{h}", name, len(poses), len(ts),
                              round(float(np.median(t)) / len(poses) * 1e6, 1),
                              round(len(poses) / float(np.median(t)), 1), round(float(np.median(base_t / t)), 3),
                              same[name] if name in _SAME_PICTURE else None))
    return rows


def _run_render(args: argparse.Namespace) -> int:
    from tolman.bench import _report, parse_size

    ids = check_ids(args.ids)
    sizes = [parse_size(s) for s in args.obs]
    poses = positive_int("--poses", args.poses)
    repeats = positive_int("--repeats", args.repeats)
    if repeats < 2:
        raise ValueError(f"--repeats must be at least 2 (the first pass also checks pixels), got {repeats}")
    positive_int("--seed", args.seed, allow_zero=True)
    alternatives = args.alternatives or list(ALTERNATIVES)
    unknown = [a for a in alternatives if a not in ALTERNATIVES]
    if unknown:
        raise ValueError(f"--alternatives: unknown {', '.join(unknown)}; known: {', '.join(ALTERNATIVES)}")
    rows = [r for i in ids for s in sizes for r in measure_render(i, s, poses, repeats, args.seed, alternatives)]
    return _report(rows, args.csv)


def add_bench_render_parser(sub: argparse._SubParsersAction) -> None:
    from tolman.bench import CSV_HELP, default_csv

    render = sub.add_parser("render", help="where a TinyRenderer frame's time goes, and render-path alternatives "
                                           "vs the baseline (ratios, same run)")
    render.add_argument("--ids", nargs="+", metavar="ID", default=["Tolman/CrossMaze-v0"],
                        help="env ids, or module:Id (default: Tolman/CrossMaze-v0)")
    render.add_argument("--obs", nargs="+", metavar="WxH", default=["114x64"], help="sizes (default 114x64)")
    render.add_argument("--poses", type=int, default=100, help="poses of a seeded random walk (default 100)")
    render.add_argument("--repeats", type=int, default=11,
                        help="interleaved passes; the first checks pixels and is not timed (default 11)")
    render.add_argument("--alternatives", nargs="+", metavar="NAME", help=f"rows besides the baseline (default: "
                        f"all of {' '.join(ALTERNATIVES)})")
    render.add_argument("--seed", type=int, default=0)
    render.add_argument("--csv", type=Path, default=default_csv("render"), help=CSV_HELP)
    render.set_defaults(func=_run_render)
