"""The flight-board emulator: a PX4/ArduPilot-like autopilot speaking MAVLink, flying the World's airframe with its
own attitude and rate loops, and the LiDAR-inertial odometry that streams ODOMETRY beside it."""
