"""The WitMotion IMUs on the arm's end disks: the unit's registers and sensor noise, and its stream and Modbus
emulators."""
