"""The SITL harness: the JSBSim vehicle of ``flight.sitl`` joined with a camera rendered by ``perception.world``.

``curiosity sitl --scene-seed S`` plays both the autopilot and the camera (DESIGN.md §1), so that
``flight`` never imports ``perception``:

- ``placement``: where the scene lies on the Earth (by default its aim point is ``r_max`` due south
  of the vehicle's home, so home is the paper's start point) and the vehicle's position in the
  scene's frame;
- ``camera``: one frame from a vehicle state: the pose of an ideal gimbal aimed at the aim point,
  the render, the subject's box, the JPEG and the ``camera/frame`` and ``sim/truth`` payloads;
- ``harness``: the vehicle's thread and a camera thread on the vehicle's clock, publishing on Zenoh
  and answering ``sim/views`` with the scene's disk views.

Importing this package loads neither MuJoCo nor JSBSim; ``camera`` and ``harness`` do.
"""
from hil.sim.placement import DiskPlacement, default_disk_origin

__all__ = ["DiskPlacement", "default_disk_origin"]
