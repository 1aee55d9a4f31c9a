# The AET vehicle: geometry, limits, masses and the arm calibration block.
vehicle:
  name: aet
