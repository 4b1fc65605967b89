# The AX-12A present load register (address 40) as the mock bus and the batch simulation read it
# (oal_driver.mock.load_register). Units: 1 unit = 1/1023 of the maximum torque (~0.1 %), the
# register's own step (ROBOTIS e-manual, AX-12A control table, Present Load).
#
# What the register is (shared/notes/ax12a-protocol1.md, the e-manual): not a torque sensor but the
# servo's drive output inferred from its internal output ratio; bits 0..9 the magnitude, bit 10 the
# direction (0 CCW, 1 CW), bits 11..15 zero. The model reads the drive output the simulated servo
# needs (the World's joint torque over the full-drive torque = stall torque at the supply voltage,
# robot.yaml actuator), saturated at the torque limit (register 34), then adds the figures below.
#
# No vendor publishes noise, offset or dead band figures for this register ("it may be inaccurate
# for measuring weight or torque", e-manual); each figure below says what it is derived from or that
# it is an assumption, and how a lab measures it on its servos (docs/perception.md).
present_load:
  # Gaussian read noise, standard deviation, independent per read (units). Derived: under the default
  # compliance slope (32 ticks) one tick of position error moves the drive output by 1023 / 32 = 32
  # units, and the potentiometer reading jitters (assumed sd 1/4 tick): 32 / 4 = 8 units.
  # Measure: 500 reads of a servo holding a fixed load; their sd.
  noise_sd_units: 8.0
  # Offset of each servo, fixed per servo, drawn once per servo from N(0, sd) (units). Assumed 4 units
  # (0.4 %, a servo-to-servo spread of the inferred output). Measure: per servo, the mean of 500 reads
  # holding a known torque (a weight on a lever arm) minus that torque in units.
  offset_sd_units: 4.0
  # Dead band (units): a reading (drive output + offset + noise) below this magnitude reads 0. Derived
  # from punch (register 48, default 32, e-manual): the servo's smallest output outside the compliance
  # margin is punch and inside it the output is 0, so no output between 0 and punch occurs; a reading
  # under half of punch is the drive at rest. Measure: the smallest non-zero |reading| seen.
  dead_band_units: 16
