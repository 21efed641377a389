"""Headless MuJoCo rendering of scenes: all disk views at once, or any camera pose.

One :class:`SceneRenderer` per process: it owns one EGL/OpenGL context (``MUJOCO_GL=egl``; on
these machines Mesa's software renderer) that is reused for every view and every scene. Each new
scene gets its own compiled model and MuJoCo render context (~25 ms, measured in
``curiosity bench world``); the last scene's are kept, so ``render_pose`` on the same scene is cheap.

``render_disk`` draws the views as tiles of one offscreen buffer (one ``mjr_render`` per tile
viewport, one read-back per pass) in three passes per size: RGB; instance ids (MuJoCo's
segmentation rendering, ``mjRND_SEGMENT | mjRND_IDCOLOR``); and the subject alone, whose pixel
counts give the visible fraction (see ``perception.world.truth``). No shadows, no multisampling.

``render_camera`` draws one ``width × height`` frame from any pose (``render_pose`` is its square
case). The camera's frustum is set by its vertical extent only (``frustum_bottom``/``top`` for
``fov_deg``, as ``_SceneGL.set_camera`` does); MuJoCo widens it to the viewport's aspect, so a
wider frame sees more to the sides and its centre ``height × height`` square is, ray for ray, the
square render of the same height (when ``width − height`` is even, so the square starts on a
whole pixel). Its ``texture_lod_bias`` shifts the ground texture's mipmap level: a frame ``m``
times taller than a view filters the ground ``log2(m)`` levels finer than the view's render does,
so the frame's pixels on the view's rays differ from that render (by 0.5–2.6 grey levels on
average, measured on checker grounds); a bias of ``log2(m)`` filters it as the view's render
does, and those pixels agree to ~0.05 grey levels. Only the ground is textured this way (the
objects' palette texels are constant per face).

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
    """Largest ``render_pose`` image side and ``render_camera`` height; a ``render_camera`` width may
    reach ``max_buffer_px`` (the buffer grows to the largest frame asked for)."""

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

    def set_ground_lod_bias(self, bias: float) -> None:
        """Add ``bias`` mipmap levels to the ground texture's filtering (0 = OpenGL's choice)."""
        from OpenGL import GL
        GL.glBindTexture(GL.GL_TEXTURE_2D, int(self.con.texture[self.model.tex("ground").id]))
        GL.glTexParameterf(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_LOD_BIAS, float(bias))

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
    def _draw(self, sgl: _SceneGL, poses, tile_wh: tuple[int, int], layout: tuple[int, int], groups,
              segment: bool, sky: bool = False) -> np.ndarray:
        """Tiles ``w × h`` of every camera ``(position, forward, up)`` in ``poses``: uint8
        [n, h, w, 3] (RGB) or instance ids uint8 [n, h, w]."""
        lut = sgl.prepare(groups, segment, sky)
        w, h = tile_wh
        cols, rows = layout
        per_pass = cols * rows
        out = np.empty((len(poses), h, w) + (() if segment else (3,)), np.uint8)
        buf = np.empty((rows * h, cols * w, 3), np.uint8)
        for start in range(0, len(poses), per_pass):
            chunk = poses[start:start + per_pass]
            for t, pose in enumerate(chunk):
                sgl.set_camera(pose)
                col, row = t % cols, t // cols
                mujoco.mjr_render(mujoco.MjrRect(col * w, (rows - 1 - row) * h, w, h), sgl.scn, sgl.con)
            mujoco.mjr_readPixels(buf, None, mujoco.MjrRect(0, 0, cols * w, rows * h), sgl.con)
            tiles = buf[::-1].reshape(rows, h, cols, w, 3).swapaxes(1, 2).reshape(-1, h, w, 3)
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
            tile = (size, size)
            rgb = self._draw(sgl, poses, tile, lay, all_groups, segment=False)
            # The ground can be left out of the id pass: every object lies at z >= 0 and every disk
            # camera above the ground, so the ground hides nothing and its pixels read 0 either way.
            mask = self._draw(sgl, poses, tile, lay, all_groups[1:], segment=True)
            alone = self._draw(sgl, poses, tile, lay, (mjcf.GROUP_SUBJECT,), segment=True)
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
        return self.render_camera(scene, pose, size, size)

    def render_camera(self, scene: Scene, pose: CameraPose, width_px: int, height_px: int,
                      texture_lod_bias: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """RGB uint8 [H, W, 3] and instance-id mask uint8 [H, W] of a ``W × H`` camera frame.

        The vertical field of view is ``scene.disk.fov_deg``, the horizontal one follows from the
        aspect; the frame's centre ``H × H`` square is ``render_pose(scene, pose, H)`` when
        ``W − H`` is even. ``texture_lod_bias`` (mipmap levels, in [0, 8]) filters the ground as a
        frame that much smaller would (module docstring). Mask ids and sky as in :meth:`render_pose`.
        """
        bias = texture_lod_bias
        if isinstance(bias, bool) or not (isinstance(bias, (int, float)) and 0.0 <= bias <= 8.0):
            raise ValueError(f"render_camera texture_lod_bias must be a number in [0, 8], got {texture_lod_bias!r}")
        for name, value, hi in (("width_px", width_px, self.config.max_buffer_px),
                                ("height_px", height_px, self.config.max_pose_size)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not MIN_SIZE <= value <= hi:
                raise ValueError(f"render_camera {name} must be an integer in {MIN_SIZE}..{hi}, got {value!r}")
        axes = camera_axes(pose)[:3]   # validates the pose before any drawing
        wh = (int(width_px), int(height_px))
        sgl = self._scene_gl(scene, wh)
        groups = (mjcf.GROUP_GROUND, mjcf.GROUP_SUBJECT, mjcf.GROUP_CONFUSOR, mjcf.GROUP_OBSTRUCTION)
        if texture_lod_bias:
            sgl.set_ground_lod_bias(texture_lod_bias)
        try:
            rgb = self._draw(sgl, [axes], wh, (1, 1), groups, segment=False, sky=True)[0]
        finally:
            if texture_lod_bias:
                sgl.set_ground_lod_bias(0.0)
        mask = self._draw(sgl, [axes], wh, (1, 1), groups, segment=True)[0]
        return rgb, mask
