"""The live view's 3D scene: the UAV, the arm as the estimate sees it, the desired shape ghosted, the tip target.

Messages are Foxglove's well-known ``foxglove.SceneUpdate`` and ``foxglove.FrameTransforms`` in their JSON
encoding (the Foxglove app decodes JSON for its own schemas; a test client needs only ``JSON.parse``). Frames:

* ``world``: the estimate's world frame (ENU, z up: ``UavEstimate.position_m``);
* ``uav``: the body frame V (x forward, y left, z up), from the estimate's position and quaternion;
* ``arm_base``: B, fixed in V by ``ArmModel.T_VB`` (R_y(π), 140 mm below): the arm hangs down along +z_B.

The desired shape is drawn ghosted from the tendon set-point (through the calibrated motor map); the tip target is
the tool point of the loops' final desired shape (what ``tip_pose`` or a mission asked for). The arm is drawn in
``arm_base`` from the forward kinematics of the sections (``aet_rt.kinematics.fk``): each
section's backbone as a line through points along its arc, each end disk as a flat cylinder at
``fk.disk_poses``. Everything here runs on the recorder's writer thread, never on the control loop.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from aet_rt.kinematics import fk
from aet_rt.kinematics.model import ArmModel
from aet_rt.kinematics.so3 import FloatArray

ARC_POINTS = 9  # per section, ends included: a 132° bend drawn in 16.5° steps looks round
DISK_RADIUS_FACTOR = 1.4  # disks drawn this much wider than the tendon radius (the tendons run through them)
FRAME_ARM_M = 0.159  # UAV drawing: half the 318 mm frame diagonal, centre to rotor
ESTIMATE_RGBA = (0.15, 0.55, 0.95, 1.0)
DESIRED_RGBA = (1.0, 0.6, 0.1, 0.3)  # ghosted: the desired shape shows through the estimate
TARGET_RGBA = (1.0, 0.15, 0.1, 0.9)
UAV_RGBA = (0.75, 0.75, 0.78, 1.0)
_IDENTITY = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
_PRIMITIVES = ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models")


def stamp(t: float) -> dict[str, int]:
    ns = int(t * 1e9) if t > 0.0 else 0
    return {"sec": ns // 10**9, "nsec": ns % 10**9}


def _color(rgba: tuple[float, float, float, float]) -> dict[str, float]:
    return {"r": rgba[0], "g": rgba[1], "b": rgba[2], "a": rgba[3]}


def _vec(p: Any) -> dict[str, float]:
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def quaternion_of(R: FloatArray) -> dict[str, float]:
    """The unit quaternion (x, y, z, w) of a rotation matrix (Shepperd's method: stable for every rotation)."""
    m = R.tolist()
    trace = m[0][0] + m[1][1] + m[2][2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = ((m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s, 0.25 * s)
    elif m[0][0] >= m[1][1] and m[0][0] >= m[2][2]:
        s = 2.0 * math.sqrt(1.0 + m[0][0] - m[1][1] - m[2][2])
        q = (0.25 * s, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s, (m[2][1] - m[1][2]) / s)
    elif m[1][1] >= m[2][2]:
        s = 2.0 * math.sqrt(1.0 + m[1][1] - m[0][0] - m[2][2])
        q = ((m[0][1] + m[1][0]) / s, 0.25 * s, (m[1][2] + m[2][1]) / s, (m[0][2] - m[2][0]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m[2][2] - m[0][0] - m[1][1])
        q = ((m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, 0.25 * s, (m[1][0] - m[0][1]) / s)
    return {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}


def _pose(T: FloatArray) -> dict[str, Any]:
    return {"position": _vec(T[:3, 3]), "orientation": quaternion_of(T[:3, :3])}


def entity(t: float, frame: str, name: str, **primitives: list[dict[str, Any]]) -> dict[str, Any]:
    """A SceneEntity with every primitive list present (empty unless given): frame-locked, replaced by id."""
    out: dict[str, Any] = {"timestamp": stamp(t), "frame_id": frame, "id": name, "lifetime": {"sec": 0, "nsec": 0},
                           "frame_locked": True, "metadata": []}
    for kind in _PRIMITIVES:
        out[kind] = primitives.get(kind, [])
    return out


class SceneBuilder:
    """SceneUpdate and FrameTransforms messages (as dicts for orjson) from the latest estimate and set-points."""

    def __init__(self, model: ArmModel) -> None:
        g = model.geometry
        self.lengths, self.tool = g.lengths_m, g.tool_m
        self.disk_radii = g.radii_m * DISK_RADIUS_FACTOR
        self.T_VB = model.T_VB
        self._model = model
        self._fractions = np.linspace(0.0, 1.0, ARC_POINTS)

    # --- frames -----------------------------------------------------------------------------------------------
    def transforms(self, t: float, estimate: Any) -> dict[str, Any]:
        """world → uav (the estimate; identity while it has no finite pose) and uav → arm_base (fixed)."""
        p, q = estimate.position_m.tolist(), estimate.quaternion.tolist()  # q: (w, x, y, z)
        if not all(math.isfinite(c) for c in p + q):
            p, q = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
        world = {"timestamp": stamp(t), "parent_frame_id": "world", "child_frame_id": "uav",
                 "translation": _vec(p), "rotation": {"x": q[1], "y": q[2], "z": q[3], "w": q[0]}}
        base = {"timestamp": stamp(t), "parent_frame_id": "uav", "child_frame_id": "arm_base",
                "translation": _vec(self.T_VB[:3, 3]), "rotation": quaternion_of(self.T_VB[:3, :3])}
        return {"transforms": [world, base]}

    # --- the scene --------------------------------------------------------------------------------------------
    def shape_of_tendons(self, d_m: FloatArray | None) -> FloatArray | None:
        """The shape w (3, 2) the calibrated motor map gives for motor displacements ``d_m`` (m), or None."""
        if d_m is None or not bool(np.all(np.isfinite(d_m))):
            return None
        w: FloatArray = self._model.shape_from_motors(np.asarray(d_m) * 1e3).w
        return w

    def scene(self, t: float, shape_w: FloatArray | None, desired_w: FloatArray | None,
              target_w: FloatArray | None = None) -> dict[str, Any]:
        """The UAV, the estimated arm, the desired arm ghosted and the tip target (a shape None or not finite:
        its entity is deleted, so a stale drawing does not stay)."""
        arms = [(name, w) for name, w in (("arm/estimate", shape_w), ("arm/desired", desired_w),
                                          ("tip_target", target_w))
                if w is not None and bool(np.all(np.isfinite(w)))]
        entities = [self._uav(t)]
        if arms:  # every shape in one forward-kinematics call: the numpy calls, not the arithmetic, cost here
            poses, points = self.kinematics(np.stack([w for _, w in arms]))
            for (name, _), T, line in zip(arms, poses, points, strict=True):
                if name == "tip_target":
                    entities.append(self._target(t, T[2]))
                else:
                    rgba = ESTIMATE_RGBA if name == "arm/estimate" else DESIRED_RGBA
                    entities.append(self._arm(t, name, T, line, rgba))
        gone = {"arm/estimate", "arm/desired", "tip_target"} - {name for name, _ in arms}
        deletions = [{"timestamp": stamp(t), "type": 0, "id": name} for name in sorted(gone)]
        return {"deletions": deletions, "entities": entities}

    def _uav(self, t: float) -> dict[str, Any]:
        c = FRAME_ARM_M / math.sqrt(2.0)
        rotors = [{"pose": {"position": {"x": x, "y": y, "z": 0.03}, "orientation": _IDENTITY["orientation"]},
                   "size": {"x": 0.127, "y": 0.127, "z": 0.01}, "bottom_scale": 1.0, "top_scale": 1.0,
                   "color": _color((0.3, 0.3, 0.3, 0.6))} for x, y in ((c, c), (c, -c), (-c, c), (-c, -c))]
        body = {"pose": _IDENTITY, "size": {"x": 0.12, "y": 0.12, "z": 0.05}, "color": _color(UAV_RGBA)}
        arms = [{"pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": o},
                 "size": {"x": 2 * FRAME_ARM_M, "y": 0.015, "z": 0.015}, "color": _color(UAV_RGBA)}
                for o in ({"x": 0.0, "y": 0.0, "z": 0.3826834, "w": 0.9238795},
                          {"x": 0.0, "y": 0.0, "z": -0.3826834, "w": 0.9238795})]
        forward = {"pose": _IDENTITY, "shaft_length": 0.15, "shaft_diameter": 0.01, "head_length": 0.04,
                   "head_diameter": 0.03, "color": _color((0.9, 0.2, 0.2, 1.0))}
        return entity(t, "uav", "uav", cubes=[body, *arms], cylinders=rotors, arrows=[forward])

    def kinematics(self, w: FloatArray) -> tuple[FloatArray, FloatArray]:
        """For shapes ``w`` (K, 3, 2): the end-disk poses T_B^{S_i} (K, 3, 4, 4) and points along the three arcs
        in B (K, 3 · ARC_POINTS, 3). The section transform at arc fraction s is the exponential of s·(L e_z, w),
        applied in the frame of the section's base disk."""
        s = self._fractions
        _, p = fk.section_rotations_translations(s[:, None, None, None] * w[None],
                                                 s[:, None, None] * self.lengths[None, None])  # (N, K, 3, 3)
        poses = fk.disk_poses(w, self.lengths)
        eye = np.broadcast_to(np.eye(4), (w.shape[0], 1, 4, 4))
        bases = np.concatenate([eye, poses[:, :2]], axis=1)  # S_0 = B, S_1, S_2: (K, 3, 4, 4)
        points = np.einsum("kijl,nkil->kinj", bases[..., :3, :3], p) + bases[:, :, None, :3, 3]
        return poses, points.reshape(w.shape[0], -1, 3)

    def _arm(self, t: float, name: str, poses: FloatArray, points: FloatArray,
             rgba: tuple[float, float, float, float]) -> dict[str, Any]:
        color = _color(rgba)
        line = {"type": 0, "pose": _IDENTITY, "thickness": 0.012, "scale_invariant": False,
                "points": [{"x": x, "y": y, "z": z} for x, y, z in points.tolist()], "color": color, "colors": [],
                "indices": []}
        disks = [{"pose": _pose(T), "size": {"x": 2 * r, "y": 2 * r, "z": 0.006}, "bottom_scale": 1.0,
                  "top_scale": 1.0, "color": color} for T, r in zip(poses, self.disk_radii.tolist(), strict=True)]
        r0 = 2.0 * float(self.disk_radii[0])  # the base disk: drawn as wide as the first end disk
        base = {"pose": _IDENTITY, "size": {"x": r0, "y": r0, "z": 0.006}, "bottom_scale": 1.0, "top_scale": 1.0,
                "color": color}
        return entity(t, "arm_base", name, lines=[line], cylinders=[base, *disks])

    def _target(self, t: float, last_disk: FloatArray) -> dict[str, Any]:
        """The tip target: the tool point of the final desired shape (where the arm's controllers are going)."""
        tip = last_disk[:3, 3] + last_disk[:3, :3] @ self.tool
        sphere = {"pose": {"position": _vec(tip), "orientation": _IDENTITY["orientation"]},
                  "size": {"x": 0.03, "y": 0.03, "z": 0.03}, "color": _color(TARGET_RGBA)}
        return entity(t, "arm_base", "tip_target", spheres=[sphere])
