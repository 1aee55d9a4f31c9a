"""Trajectory planning for the 100 Hz configuration and UAV position loops (docs/control-and-planning.md).

Pure numpy/scipy; no event loop and no clock (times are arguments).

- ``min_jerk``: :class:`Quintic` (one minimum-jerk piece), peak speed/acceleration of rest-to-rest moves.
- ``minco``: :func:`solve_minco` (banded multi-piece minimum jerk), :func:`minco_gradient` (adjoint),
  :func:`allocate_durations`, :func:`optimise_durations`, :func:`plan_through_points`.
- ``rotation``: :class:`RotationSpline`, :class:`Se3Trajectory`, :func:`flat_attitude`.
- ``shapes``: :func:`circle`, :func:`heart`, :func:`figure_eight`, :func:`rectangle` (UAV set-points).
- ``whole_body``: :class:`WholeBodyIk`, :func:`predicted_arm_motion` (arm feed-forward for the UAV controller).
- ``arm_trajectory``: speed-limited motor-space moves (:func:`plan_shape_moves`), :func:`section_swing`.
"""
