"""One headless PyBullet client per env: static mesh, movable bodies and the egocentric camera.

The world is built once in ``__init__`` and only *moved* afterwards: ``resetSimulation`` plus reload leaks
memory (bullet3 #2898) and so does repeated ``loadTexture`` (#2216). No physics is stepped; bodies are
visual only and collision is solved in :mod:`tolman.kinematics`.
"""

from __future__ import annotations

import math
import os
import pkgutil
import sys
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from tolman.geometry import MeshData


@contextmanager
def _silenced(fd: int) -> Iterator[None]:
    """Silence a C-level file descriptor (1 or 2): PyBullet's C module prints banners there, past Python's
    ``sys.stdout`` / ``sys.stderr``."""
    (sys.stdout if fd == 1 else sys.stderr).flush()
    try:
        saved = os.dup(fd)
    except OSError:  # no real stream (some notebook kernels): nothing to silence
        yield
        return
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def _import_pybullet() -> tuple[Any, Any]:
    """``pybullet`` and ``pybullet_utils.bullet_client``; the C module prints "pybullet build time: ..." on fd 2 at
    import, which every ``tolman`` command then showed."""
    with _silenced(2):
        import pybullet
        from pybullet_utils import bullet_client as client
    return pybullet, client


pb, bullet_client = _import_pybullet()

RENDERERS = ("tiny", "egl")
#: Where bodies start before an episode places them.
_PARKING = (0.0, 0.0, -50.0)
#: TinyRenderer loops forever when a vertex lies exactly in the camera's plane (view depth 0), which grid
#: geometry and a lattice of agent positions make likely. Nudging the eye by an offset that no grid or step
#: length is a multiple of makes an exact hit as unlikely as any other float coincidence.
_EYE_NUDGE = (7.548776662e-5, 5.698402910e-5)
#: ``createVisualShape`` never releases its references to the vertex, index, uv and normal sequences it is given
#: (nor to their items), so each call leaked that mesh's Python data: ~1.3 MB per Playroom make/close cycle.
#: Passing the *same* tuples for identical meshes turns the leak into a cache of one copy per distinct mesh.
_MESH_ARGS: dict[tuple[tuple, ...], tuple[tuple, ...]] = {}


class World:
    """A DIRECT PyBullet client holding the scene of one env."""

    def __init__(self, renderer: str = "tiny") -> None:
        if renderer not in RENDERERS:
            raise ValueError(f"renderer must be one of {RENDERERS}, got {renderer!r}")
        with _silenced(1):  # the banner PyBullet prints on connect: noise, once per env
            self.client = bullet_client.BulletClient(connection_mode=pb.DIRECT)
        self.renderer_flag = pb.ER_TINY_RENDERER
        self.renderer = "tiny"
        self._egl_plugin: int | None = None
        if renderer == "egl":
            self._try_egl()
        self._textures: dict[str, int] = {}
        self._rgba: dict[int, tuple[float, ...]] = {}
        self._hidden: set[int] = set()
        self._proj: dict[tuple[int, int, float, float, float], list[float]] = {}

    def _try_egl(self) -> None:
        egl = pkgutil.get_loader("eglRenderer")
        plugin = -1
        if egl is not None:
            with _silenced(1):  # the plugin's own banner
                plugin = self.client.loadPlugin(egl.get_filename(), "_eglRendererPlugin")
        if plugin < 0:
            warnings.warn("renderer='egl': the EGL plugin could not be loaded; falling back to TinyRenderer",
                          RuntimeWarning, stacklevel=3)
            return
        self._egl_plugin = plugin
        self.renderer_flag = pb.ER_BULLET_HARDWARE_OPENGL
        self.renderer = "egl"

    # ------------------------------------------------------------------ scene
    def texture(self, png: Path) -> int:
        """Load a texture once per client; repeated loads leak in PyBullet (#2216)."""
        key = str(png)
        if key not in self._textures:
            self._textures[key] = self.client.loadTexture(key)
        return self._textures[key]

    def add_mesh(self, mesh: MeshData, texture: int | None = None,
                 position: tuple[float, float, float] = _PARKING) -> int:
        """Create a visual-only body from ``mesh``, parked below the floor until an episode places it."""
        key = (tuple(mesh.vertices), tuple(mesh.indices), tuple(mesh.uvs), tuple(mesh.normals))
        vertices, indices, uvs, normals = _MESH_ARGS.setdefault(key, key)
        vs = self.client.createVisualShape(
            pb.GEOM_MESH, vertices=vertices, indices=indices, uvs=uvs, normals=normals, rgbaColor=[1, 1, 1, 1],
        )
        body = self.client.createMultiBody(baseMass=0, baseVisualShapeIndex=vs, basePosition=list(position))
        self._rgba[body] = (1.0, 1.0, 1.0, 1.0)
        if texture is not None:
            self.client.changeVisualShape(body, -1, textureUniqueId=texture)
        return body

    def set_texture(self, body: int, texture: int) -> None:
        self.client.changeVisualShape(body, -1, textureUniqueId=texture)

    def set_color(self, body: int, rgba: tuple[float, ...]) -> None:
        self._rgba[body] = tuple(rgba)
        if body not in self._hidden:
            self.client.changeVisualShape(body, -1, rgbaColor=list(rgba))

    def place(self, body: int, x: float, y: float, z: float = 0.0, yaw: float = 0.0) -> None:
        quat = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
        self.client.resetBasePositionAndOrientation(body, (x, y, z), quat)

    def hide(self, body: int) -> None:
        """Hide by zero alpha: TinyRenderer skips such shapes outright, while a body parked out of view
        still costs its vertex work (measured: 60 parked boxes +0.6 ms a frame, 60 transparent ones +0)."""
        if body not in self._hidden:
            self._hidden.add(body)
            self.client.changeVisualShape(body, -1, rgbaColor=[*self._rgba.get(body, (1, 1, 1, 1))[:3], 0.0])

    def show(self, body: int) -> None:
        if body in self._hidden:
            self._hidden.discard(body)
            self.client.changeVisualShape(body, -1, rgbaColor=list(self._rgba.get(body, (1, 1, 1, 1))))

    # ----------------------------------------------------------------- camera
    def projection(self, width: int, height: int, fov_deg: float, near: float, far: float) -> list[float]:
        key = (width, height, fov_deg, near, far)
        if key not in self._proj:
            self._proj[key] = self.client.computeProjectionMatrixFOV(fov_deg, width / height, near, far)
        return self._proj[key]

    def render(self, eye: tuple[float, float, float], yaw: float, width: int, height: int, fov_deg: float,
               near: float, far: float, pitch: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """RGBA (H, W, 4) uint8 and the raw non-linear depth buffer (H, W) float32, both fresh arrays."""
        eye = (eye[0] + _EYE_NUDGE[0], eye[1] + _EYE_NUDGE[1], eye[2])
        cp = math.cos(pitch)
        target = (eye[0] + math.cos(yaw) * cp, eye[1] + math.sin(yaw) * cp, eye[2] + math.sin(pitch))
        up = (0.0, 0.0, 1.0) if abs(pitch) < 1.5 else (math.cos(yaw), math.sin(yaw), 0.0)
        view = self.client.computeViewMatrix(eye, target, up)
        _, _, rgba, depth, _ = self.client.getCameraImage(
            width, height, view, self.projection(width, height, fov_deg, near, far),
            renderer=self.renderer_flag, shadow=0, flags=pb.ER_NO_SEGMENTATION_MASK,
        )
        return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4), np.asarray(depth).reshape(height, width)

    def close(self) -> None:
        client = getattr(self, "client", None)
        if client is None:
            return
        if self._egl_plugin is not None:
            client.unloadPlugin(self._egl_plugin)
        client.disconnect()
        self.client = None  # type: ignore[assignment]


def linear_depth(buffer: np.ndarray, near: float, far: float) -> np.ndarray:
    """Metric depth along the view axis from OpenGL's non-linear depth buffer."""
    return far * near / (far - (far - near) * buffer)
