"""Headless MuJoCo rendering of scenes: all disk views at once, or any camera pose.

One :class:`SceneRenderer` per process: it owns one EGL/OpenGL context (``MUJOCO_GL=egl``; on
these machines Mesa's software renderer) that is reused for every view and every scene. Each new
scene gets its own compiled model and MuJoCo render context (~25 ms, measured in
``curiosity bench world``); the last scene's are kept, so ``render_pose`` on the same scene is cheap.

``render_disk`` draws the views as tiles of one offscreen buffer (one ``mjr_render`` per tile
viewport, one read-back per pass) in three passes per size: RGB; instance ids (MuJoCo's
segmentation rendering, ``mjRND_SEGMENT | mjRND_IDCOLOR``); and the subject alone, whose pixel
counts give the visible fraction (see ``perception.world.truth``). No shadows, no multisampling.

Not thread-safe: call a renderer from one thread at a time (it makes its context current on
every call, so that thread may change between calls).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from flight.geometry import CameraPose, DiskConfig, all_grid_points, grid_pose
from perception.world import mjcf, truth
from perception.world.camera import camera_axes
from perception.world.scene import Scene

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
import mujoco  # noqa: E402  (after the GL platform is chosen)


@dataclass(frozen=True)
class RenderConfig:
    """Parameters of the renderer and of its ground truth."""

    min_visible_area_frac: float = truth.MIN_VISIBLE_AREA_FRAC
    """Fraction of the image the subject must cover to be ``visible`` (ours; see truth.py)."""
    min_visible_floor_px: int = truth.MIN_VISIBLE_FLOOR_PX
    """Lower bound of the visible threshold, pixels (ours)."""
    max_buffer_px: int = 4096
    """Largest side of the offscreen tile buffer (safe on any OpenGL; views are tiled to fit)."""
    max_pose_size: int = 1024
    """Largest ``render_pose`` image side (the buffer is made at least this tall and wide)."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_visible_area_frac < 1.0 or self.min_visible_floor_px < 1:
            raise ValueError("RenderConfig: min_visible_area_frac must be in [0, 1) and min_visible_floor_px >= 1")
        if self.max_buffer_px < 64 or not 16 <= self.max_pose_size <= self.max_buffer_px:
            raise ValueError("RenderConfig: need max_buffer_px >= 64 and 16 <= max_pose_size <= max_buffer_px")


DEFAULT_RENDER = RenderConfig()
MIN_SIZE, MAX_SIZE = 16, 1024


@dataclass(frozen=True, eq=False)
class DiskViews:
    """Every disk view of a scene at one size, with ground truth ([orbit k, angle j] first)."""

    scene: Scene
    size: int
    rgb: np.ndarray
    """uint8 [n_orbits, n_angles, N, N, 3], orbit inner -> outer, angle index 0..n_angles-1."""
    mask: np.ndarray
    """uint8 [n_orbits, n_angles, N, N] instance ids (0 ground, 1 subject, 2.. confusors, obstructions)."""
    box: np.ndarray
    """float32 [n_orbits, n_angles, 4] the subject's visible pixels x1, y1, x2, y2; NaN where not visible."""
    visible: np.ndarray
    """bool [n_orbits, n_angles]: at least ``truth.min_visible_px(N)`` subject pixels."""
    visible_frac: np.ndarray
    """float32 [n_orbits, n_angles]: visible subject pixels / pixels it would cover unoccluded."""
    visible_px: np.ndarray
    """int32 [n_orbits, n_angles]: visible subject pixels."""
    confusor_box: np.ndarray
    """float32 [n_orbits, n_angles, n_confusors, 4]; NaN where that confusor is not visible."""


def _layout(size: int, n_views: int, max_px: int) -> tuple[int, int]:
    """Columns and rows of tiles per pass for ``size``-pixel views in a ``max_px`` buffer."""
    cols = max(1, min(n_views, max_px // size))
    rows = max(1, min(math.ceil(n_views / cols), max_px // size))
    return cols, rows


def _disk_layout(size: int, n_orbits: int, n_angles: int, max_px: int) -> tuple[int, int]:
    """One row of tiles per orbit when it fits (the contact-sheet shape), else the densest fit."""
    if n_angles * size <= max_px and n_orbits * size <= max_px:
        return n_angles, n_orbits
    return _layout(size, n_orbits * n_angles, max_px)


def _disk_buffer(disk: DiskConfig, sizes, max_px: int) -> tuple[dict[int, tuple[int, int]], tuple[int, int]]:
    """The tile layout of each size and the buffer (width, height) that holds the largest."""
    layouts = {s: _disk_layout(s, disk.n_orbits, disk.n_angles, max_px) for s in sizes}
    return layouts, (max(c * s for s, (c, _) in layouts.items()), max(r * s for s, (_, r) in layouts.items()))


class _SceneGL:
    """The per-scene MuJoCo objects: model, data, render context, abstract scene."""

    def __init__(self, scene: Scene, buffer_wh: tuple[int, int]):
        self.scene = scene
        self.model = mjcf.build_model(scene, buffer_wh)
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)
        self.con = mujoco.MjrContext(self.model, mujoco.mjtFontScale.mjFONTSCALE_50)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.con)
        self.scn = mujoco.MjvScene(self.model, maxgeom=self.model.ngeom + 8)
        self.opt = mujoco.MjvOption()
        self.cam = mujoco.MjvCamera()
        self.pert = mujoco.MjvPerturb()
        self.near_m, self.far_m = mjcf.clip_range_m(scene)

    def free(self) -> None:
        self.con.free()

    def prepare(self, groups: tuple[int, ...], segment: bool, sky: bool = False) -> np.ndarray | None:
        """Fill the abstract scene with the geoms of ``groups``; the id lookup table if ``segment``."""
        for g in range(len(self.opt.geomgroup)):
            self.opt.geomgroup[g] = 1 if g in groups else 0
        mujoco.mjv_updateScene(self.model, self.data, self.opt, self.pert, self.cam,
                               mujoco.mjtCatBit.mjCAT_ALL, self.scn)
        flags = mujoco.mjtRndFlag
        for f in (flags.mjRND_SHADOW, flags.mjRND_REFLECTION, flags.mjRND_FOG, flags.mjRND_HAZE):
            self.scn.flags[f] = 0
        self.scn.flags[flags.mjRND_SKYBOX] = int(sky and not segment)
        self.scn.flags[flags.mjRND_SEGMENT] = int(segment)
        self.scn.flags[flags.mjRND_IDCOLOR] = int(segment)
        if not segment:
            return None
        lut = np.zeros(self.scn.ngeom + 2, np.uint8)
        for i in range(self.scn.ngeom):
            geom = self.scn.geoms[i]
            if geom.segid >= 0 and geom.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                lut[geom.segid + 1] = geom.objid    # model geom id == instance id (see mjcf)
        return lut

    def set_camera(self, axes: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
        """Point the abstract scene's (mono) camera along ``(position, forward, up)``."""
        pos, forward, up = axes
        half = self.near_m * math.tan(math.radians(self.scene.disk.fov_deg) / 2.0)
        for c in (self.scn.camera[0], self.scn.camera[1]):
            c.pos, c.forward, c.up = pos, forward, up
            c.frustum_center, c.frustum_bottom, c.frustum_top = 0.0, -half, half
            c.frustum_near, c.frustum_far, c.orthographic = self.near_m, self.far_m, 0


@lru_cache(maxsize=8)
def _grid_axes(disk: DiskConfig) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]:
    """Camera position, forward and up of every grid view, in ``all_grid_points`` order."""
    return tuple(camera_axes(grid_pose(disk, k, j))[:3] for k, j in all_grid_points(disk))


def _gl_context():
    """A small headless OpenGL context (MuJoCo draws into its own offscreen buffer)."""
    backend = os.environ.get("MUJOCO_GL", "egl").lower()
    try:
        if backend == "egl":
            from mujoco import egl
            return egl.GLContext(64, 64)
        if backend == "osmesa":
            from mujoco import osmesa
            return osmesa.GLContext(64, 64)
    except Exception as exc:  # missing libEGL / Mesa: say what to install
        raise RuntimeError(f"cannot open a headless OpenGL context with MUJOCO_GL={backend} ({exc}); install "
                           "the Mesa EGL packages (bash scripts/system-deps.sh as root)") from exc
    raise RuntimeError(f"SceneRenderer renders headless: set MUJOCO_GL=egl (or osmesa), not {backend!r}")


class SceneRenderer:
    """Renders scenes from the disk (all views) or from any pose; build one, reuse it."""

    def __init__(self, sizes=(84,), config: RenderConfig = DEFAULT_RENDER):
        sizes = tuple(sizes)
        if not sizes or any(isinstance(s, bool) or not isinstance(s, (int, np.integer)) or not MIN_SIZE <= s <= MAX_SIZE
                            for s in sizes):
            raise ValueError(f"SceneRenderer sizes must be integers in {MIN_SIZE}..{MAX_SIZE}, got {sizes!r}")
        self.sizes = tuple(dict.fromkeys(int(s) for s in sizes))
        self.config = config
        self._buffer_wh = (1, 1)   # grows to the largest tile sheet asked for so far
        self._gl = _gl_context()
        self._gl.make_current()
        self._current: _SceneGL | None = None

    # -- life cycle --
    def close(self) -> None:
        """Free the GL objects; the renderer cannot be used afterwards."""
        if self._gl is None:
            return
        self._gl.make_current()
        if self._current is not None:
            self._current.free()
            self._current = None
        self._gl.free()
        self._gl = None

    def __enter__(self) -> "SceneRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _scene_gl(self, scene: Scene, need_wh: tuple[int, int]) -> _SceneGL:
        """The scene's GL objects, rebuilt for a new scene or a larger buffer."""
        if self._gl is None:
            raise RuntimeError("SceneRenderer is closed")
        self._gl.make_current()
        wh = (max(self._buffer_wh[0], need_wh[0]), max(self._buffer_wh[1], need_wh[1]))
        cur = self._current
        if cur is not None and cur.scene == scene and wh == self._buffer_wh:
            return cur
        if cur is not None:
            cur.free()
            self._current = None
        self._buffer_wh = wh
        self._current = _SceneGL(scene, wh)
        return self._current

    def load(self, scene: Scene) -> None:
        """Build the scene's model and render context now (``render_*`` do it when needed)."""
        self._scene_gl(scene, _disk_buffer(scene.disk, self.sizes, self.config.max_buffer_px)[1])

    # -- drawing --
    def _draw(self, sgl: _SceneGL, poses, size: int, layout: tuple[int, int], groups, segment: bool,
              sky: bool = False) -> np.ndarray:
        """Tiles of every camera ``(position, forward, up)`` in ``poses``: uint8 [n, size, size, 3]
        (RGB) or instance ids uint8 [n, size, size]."""
        lut = sgl.prepare(groups, segment, sky)
        cols, rows = layout
        per_pass = cols * rows
        out = np.empty((len(poses), size, size) + (() if segment else (3,)), np.uint8)
        buf = np.empty((rows * size, cols * size, 3), np.uint8)
        for start in range(0, len(poses), per_pass):
            chunk = poses[start:start + per_pass]
            for t, pose in enumerate(chunk):
                sgl.set_camera(pose)
                col, row = t % cols, t // cols
                mujoco.mjr_render(mujoco.MjrRect(col * size, (rows - 1 - row) * size, size, size), sgl.scn, sgl.con)
            mujoco.mjr_readPixels(buf, None, mujoco.MjrRect(0, 0, cols * size, rows * size), sgl.con)
            tiles = buf[::-1].reshape(rows, size, cols, size, 3).swapaxes(1, 2).reshape(-1, size, size, 3)
            tiles = tiles[:len(chunk)]
            if segment:
                ids = tiles[..., 0].astype(np.int32) | (tiles[..., 1].astype(np.int32) << 8) | (tiles[..., 2].astype(np.int32) << 16)
                out[start:start + len(chunk)] = lut[np.minimum(ids, len(lut) - 1)]
            else:
                out[start:start + len(chunk)] = tiles
        return out

    def render_disk(self, scene: Scene, sizes=None) -> dict[int, DiskViews]:
        """All ``disk.n_views`` views of ``scene`` with ground truth, one entry per size.

        ``sizes`` defaults to the renderer's sizes; the same size given twice is drawn once.
        """
        sizes = self.sizes if sizes is None else tuple(dict.fromkeys(int(s) for s in sizes))
        if any(not MIN_SIZE <= s <= MAX_SIZE for s in sizes):
            raise ValueError(f"view sizes must be in {MIN_SIZE}..{MAX_SIZE}, got {sizes!r}")
        disk = scene.disk
        poses = _grid_axes(disk)
        layouts, need_wh = _disk_buffer(disk, sizes, self.config.max_buffer_px)
        sgl = self._scene_gl(scene, need_wh)
        all_groups = (mjcf.GROUP_GROUND, mjcf.GROUP_SUBJECT, mjcf.GROUP_CONFUSOR, mjcf.GROUP_OBSTRUCTION)
        grid = (disk.n_orbits, disk.n_angles)
        ids = scene.instance_ids()
        out = {}
        for size in sizes:
            lay = layouts[size]
            rgb = self._draw(sgl, poses, size, lay, all_groups, segment=False)
            # The ground can be left out of the id pass: every object lies at z >= 0 and every disk
            # camera above the ground, so the ground hides nothing and its pixels read 0 either way.
            mask = self._draw(sgl, poses, size, lay, all_groups[1:], segment=True)
            alone = self._draw(sgl, poses, size, lay, (mjcf.GROUP_SUBJECT,), segment=True)
            min_px = truth.min_visible_px(size, self.config.min_visible_area_frac, self.config.min_visible_floor_px)
            unoccluded = (alone == ids["subject"][0]).sum(axis=(1, 2))
            box, visible, frac, count = truth.visibility(mask, unoccluded, ids["subject"][0], min_px)
            conf = []
            for cid in ids["confusor"]:
                cbox, ccount = truth.instance_boxes(mask, cid)
                cbox[ccount < min_px] = np.nan
                conf.append(cbox)
            conf_box = np.stack(conf, axis=1) if conf else np.zeros((len(poses), 0, 4), np.float32)
            out[size] = DiskViews(
                scene=scene, size=size, rgb=rgb.reshape(grid + rgb.shape[1:]), mask=mask.reshape(grid + mask.shape[1:]),
                box=box.reshape(grid + (4,)), visible=visible.reshape(grid), visible_frac=frac.reshape(grid),
                visible_px=count.reshape(grid), confusor_box=conf_box.reshape(grid + conf_box.shape[1:]))
        return out

    def render_pose(self, scene: Scene, pose: CameraPose, size: int) -> tuple[np.ndarray, np.ndarray]:
        """RGB uint8 [size, size, 3] and instance-id mask uint8 [size, size] from any camera pose.

        Mask ids: 0 ground (or nothing), 1 subject, 2.. confusors, then obstructions
        (``Scene.instance_ids``). Where the view passes over the horizon it shows a plain sky.
        """
        if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or not MIN_SIZE <= size <= self.config.max_pose_size:
            raise ValueError(f"render_pose size must be an integer in {MIN_SIZE}..{self.config.max_pose_size}, got {size!r}")
        axes = camera_axes(pose)[:3]   # validates the pose before any drawing
        size = int(size)
        sgl = self._scene_gl(scene, (size, size))
        groups = (mjcf.GROUP_GROUND, mjcf.GROUP_SUBJECT, mjcf.GROUP_CONFUSOR, mjcf.GROUP_OBSTRUCTION)
        rgb = self._draw(sgl, [axes], size, (1, 1), groups, segment=False, sky=True)[0]
        mask = self._draw(sgl, [axes], size, (1, 1), groups, segment=True)[0]
        return rgb, mask
