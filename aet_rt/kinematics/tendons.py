"""Tendon lengths of a section and their inverse (docs/arm-model.md#tendon-lengths: eq. 4 and the corrected eq. 5).

Tendon h sits at angle θ_h = h·π/2 from x_{S_{i−1}}: t1 +y, t2 −x, t3 −y, t4 +x. For routing parallel to the
backbone l1 = L + r w_x, l2 = L + r w_y, l3 = L − r w_x, l4 = L − r w_y (exact under PCC).
"""

from __future__ import annotations

import numpy as np

from aet_rt.kinematics.so3 import FloatArray


def tendon_lengths(w: FloatArray, L: FloatArray, r: FloatArray) -> FloatArray:
    """Lengths (l1, l2, l3, l4) of each section's tendons, shape (..., 3, 4), from w (..., 3, 2)."""
    L = np.asarray(L, dtype=np.float64)[:, None]
    r = np.asarray(r, dtype=np.float64)[:, None]
    rw = r * w
    return np.concatenate([L + rw, L - rw], axis=-1)


def w_from_tendon_lengths(lengths: FloatArray, r: FloatArray) -> FloatArray:
    """w (..., 3, 2) from tendon lengths (..., 3, 4): antagonistic differences, quadrant-safe, independent of L.

    c = (l3 − l1)/(2r) = α cos β and s = (l2 − l4)/(2r) = α sin β, so w = (−c, s).
    """
    r = np.asarray(r, dtype=np.float64)[:, None]
    c = (lengths[..., 2] - lengths[..., 0])[..., None] / (2.0 * r)
    s = (lengths[..., 1] - lengths[..., 3])[..., None] / (2.0 * r)
    return np.concatenate([-c, s], axis=-1)
