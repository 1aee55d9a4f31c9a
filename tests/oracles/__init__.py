"""Readable forms that exist only to check a fast production path, each beside the test that compares them.

Bit for bit unless a test says otherwise, and why. Here: the attitude EKF's covariance step and rotation matrix
(:mod:`tests.oracles.attitude_ekf`), and the numpy attitude EKF against the filterpy one (production, selectable
with ``estimation.attitude.implementation``), to a stated tolerance. The vectorised FK, aet_rt/kinematics/fk.py, is
production too (the arm model's batch poses, COM and Jacobian, used by the attitude-hold task); the scalar FK is
checked against it in tests/kinematics/test_fk.py.
"""
