"""A scene as a MuJoCo model (built with ``mujoco.MjSpec``; no physics, only what is drawn).

Layout of the model, which the renderer relies on:

* geom 0: the ground, a thin box (MuJoCo's plane geom costs ~2.5 ms per view in Mesa's software
  renderer whatever its size; a box does not), group ``GROUP_GROUND``;
* geom i (i >= 1): scene object i - 1 (``Scene.objects`` order), ONE mesh per object, coloured
  through a per-scene palette texture (one texel per part colour, constant texture coordinates
  per face, so no filtering mixes colours); subject in ``GROUP_SUBJECT``, confusors in
  ``GROUP_CONFUSOR``, obstructions in ``GROUP_OBSTRUCTION``.

So the instance id of model geom ``g`` is ``g`` itself (0 ground, 1 subject, 2.. confusors, then
obstructions), as documented in ``perception.world.scene``.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from perception.world import shapes
from perception.world.primitives import rot_z
from perception.world.scene import Scene, SceneObject

GROUP_GROUND, GROUP_SUBJECT, GROUP_CONFUSOR, GROUP_OBSTRUCTION = 0, 1, 2, 3
_GROUP = {"subject": GROUP_SUBJECT, "confusor": GROUP_CONFUSOR, "obstruction": GROUP_OBSTRUCTION}
_BUILTIN = {"checker": mujoco.mjtBuiltin.mjBUILTIN_CHECKER, "gradient": mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
            "flat": mujoco.mjtBuiltin.mjBUILTIN_FLAT}
_MARK = {"none": mujoco.mjtMark.mjMARK_NONE, "edge": mujoco.mjtMark.mjMARK_EDGE,
         "random": mujoco.mjtMark.mjMARK_RANDOM, "cross": mujoco.mjtMark.mjMARK_CROSS}
GROUND_THICKNESS_M = 0.1
SKY_TOP_RGB = (0.45, 0.62, 0.85)
SKY_HORIZON_RGB = (0.85, 0.9, 0.95)


def world_mesh(obj: SceneObject):
    """The object's mesh in ENU (rotated to its heading, moved to its position) and vertex slots."""
    mesh, slots = shapes.object_mesh(obj.type, obj.size_m)
    heading = rot_z(90.0 - obj.yaw_deg)   # compass heading of local +x -> math angle from east
    return mesh.transformed(rotation=heading, translation=(obj.east_m, obj.north_m, 0.0)), slots


def _palette(scene: Scene) -> np.ndarray:
    """uint8 [1, n_objects * N_SLOTS, 3]: the slot colours of every object, object after object."""
    rows = [shapes.slot_colours(o.hue, o.saturation, o.value) for o in scene.objects]
    return np.round(np.concatenate(rows) * 255.0).astype(np.uint8)[None]


def _add_ground(spec: mujoco.MjSpec, scene: Scene) -> None:
    g = scene.ground
    tex = spec.add_texture(name="ground", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=_BUILTIN[g.texture],
                           mark=_MARK[g.mark], width=g.texture_px, height=g.texture_px)
    tex.rgb1, tex.rgb2, tex.markrgb, tex.random = g.rgb1, g.rgb2, g.markrgb, g.random_frac
    mat = spec.add_material(name="ground", texuniform=True, texrepeat=[1.0 / g.tile_m, 1.0 / g.tile_m],
                            specular=0.0, shininess=0.0)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "ground"
    half = scene.ground_half_size_m
    spec.worldbody.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_BOX, material="ground",
                            size=[half, half, GROUND_THICKNESS_M / 2], pos=[0.0, 0.0, -GROUND_THICKNESS_M / 2],
                            group=GROUP_GROUND, contype=0, conaffinity=0)


def _add_light(spec: mujoco.MjSpec, scene: Scene) -> None:
    lt = scene.light
    spec.visual.headlight.active = 0
    spec.visual.headlight.ambient = [0.0, 0.0, 0.0]
    spec.visual.headlight.diffuse = [0.0, 0.0, 0.0]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]
    d = np.array(lt.direction)
    spec.worldbody.add_light(name="sun", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, castshadow=False,
                             dir=d.tolist(), pos=(-100.0 * d).tolist(), diffuse=[lt.diffuse] * 3,
                             ambient=[lt.ambient] * 3, specular=[lt.specular] * 3)


def build_model(scene: Scene, offscreen_wh: tuple[int, int]) -> mujoco.MjModel:
    """The compiled model of ``scene`` with an offscreen buffer of ``offscreen_wh`` pixels."""
    spec = mujoco.MjSpec()
    spec.modelname = f"scene_{scene.seed}"
    vis = spec.visual
    vis.global_.offwidth, vis.global_.offheight = int(offscreen_wh[0]), int(offscreen_wh[1])
    vis.global_.fovy = scene.disk.fov_deg
    vis.quality.shadowsize = 0          # no shadows (speed)
    vis.quality.offsamples = 0          # no multisampling: masks must be exact, and it is faster
    _add_ground(spec, scene)
    _add_light(spec, scene)
    # a plain sky for render_pose (the disk views never see past the ground; render_disk skips it)
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     rgb1=SKY_TOP_RGB, rgb2=SKY_HORIZON_RGB, width=32, height=32)

    palette = _palette(scene)
    width = palette.shape[1]
    tex = spec.add_texture(name="palette", type=mujoco.mjtTexture.mjTEXTURE_2D, width=width, height=1, nchannel=3)
    tex.data = palette.tobytes()
    mat = spec.add_material(name="palette", specular=0.3, shininess=0.1)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "palette"

    for i, obj in enumerate(scene.objects):
        mesh, slots = world_mesh(obj)
        u = (i * shapes.N_SLOTS + slots + 0.5) / width
        texcoord = np.c_[u, np.full(len(u), 0.5)]
        m = spec.add_mesh(name=f"obj{i}")
        m.uservert = mesh.vertices.ravel().tolist()
        m.usernormal = mesh.normals.ravel().tolist()
        m.usertexcoord = texcoord.ravel().tolist()
        m.userface = mesh.faces.ravel().tolist()
        m.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
        m.maxhullvert = 4    # collisions are never computed; keep the compiler's hull cheap
        spec.worldbody.add_geom(name=f"obj{i}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"obj{i}",
                                material="palette", group=_GROUP[obj.kind], contype=0, conaffinity=0)
    try:
        return spec.compile()
    except Exception as exc:  # mujoco raises ValueError or its own errors; say which scene
        raise ValueError(f"scene {scene.seed}: MuJoCo could not compile the model: {exc}") from exc


def clip_range_m(scene: Scene) -> tuple[float, float]:
    """Near and far clipping distances that hold the whole ground from any disk pose."""
    far = math.hypot(2.0 * scene.ground_half_size_m, scene.disk.h_m) * 1.5
    return 0.2, far
