"""Trajectory planning: minimum-jerk pieces, MINCO, SE(3) and arm trajectories, test shapes, whole-body IK.

Pure numpy/scipy; no event loop and no clock (times are arguments). KINEMATICS.md §9–§10.
"""
