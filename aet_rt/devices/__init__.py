"""Device drivers: one async driver per bus or link, built on :mod:`protocols` and :mod:`aet_rt.transport`.

Each driver owns its codec and its transactions (request → matched reply with a wire-time timeout) and reports
every fault as data: stale flags in the state, counters and a :class:`~aet_rt.state.DeviceHealth` record per
device. Retry policy lives in :mod:`aet_rt.devices.retry`, health bookkeeping in :mod:`aet_rt.devices.health`.
Import drivers from their modules (``aet_rt.devices.servo_bus``, ``aet_rt.devices.imu_array``, …).
"""
