"""The simulated vehicle: device emulators speaking real bytes, driven by a physics model of arm and quadrotor."""
