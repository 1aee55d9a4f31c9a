"""Controllers: the arm cascade (configuration → tension → speed), UAV position loop, modes and failsafes."""
