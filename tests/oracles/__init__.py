"""Readable forms that exist only to check a fast production path, each beside the test that compares them.

Bit for bit unless a test says otherwise, and why:
- :mod:`tests.oracles.attitude_ekf`: the attitude EKF's covariance step with F and Q built whole, and its rotation
  matrix on numpy scalars; ``test_attitude_ekf_forms`` also checks the numpy EKF against the filterpy one
  (production, selectable with ``estimation.attitude.implementation``) to a stated tolerance.
- :mod:`tests.oracles.ticks`: a timerfd's expiration count and the grid index, which the tick sources compute in
  their wake-up paths.
- :mod:`tests.oracles.wit_registers`: the WitMotion emulator's data-register words.
- ``test_sts_memory_forms``: the STS emulator's register get/set against the table's codecs (decode_raw,
  encode_register, production functions that serve as the readable form).

Elsewhere: the vectorised FK, aet_rt/kinematics/fk.py, is production (the arm model's batch poses, COM and
Jacobian, used by the attitude-hold task); the scalar FK is checked against it in tests/kinematics/test_fk.py.
"""
