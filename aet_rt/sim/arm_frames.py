"""The arm's end-disk frames and centre of mass as arrays, for the World and the tests.

The scalar model lives in :mod:`aet_rt.kinematics.disk_frames` (the runtime's feed-forward uses it too).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from aet_rt.kinematics.disk_frames import ArmConstants as ArmConstants  # re-exported: the sim's public names
from aet_rt.kinematics.disk_frames import arm_frames_scalar as arm_frames_scalar
from aet_rt.kinematics.mat3 import Mat3, as_mat3
from aet_rt.kinematics.model import ArmGeometry

FloatArray = NDArray[np.float64]


def mat3(M: FloatArray) -> Mat3:
    """A 3×3 array as a row-major 9-tuple."""
    return as_mat3(M.ravel().tolist())


def arm_frames(w: FloatArray, g: ArmGeometry) -> tuple[FloatArray, FloatArray, FloatArray]:
    """End-disk rotations R_B^{S_i} (3, 3, 3), positions (3, 3) and the arm's COM (3,) in B.

    The same model as ArmModel.disk_poses / ArmModel.com (the tests compare them), computed in plain floats.
    """
    rotations, positions, com = arm_frames_scalar(w, ArmConstants.of(g))
    return np.array(rotations).reshape(3, 3, 3), np.array(positions), np.array(com)
