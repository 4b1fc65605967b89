# AX-12A compliance presets (issue 20, Contract 4): named sets of the six registers that shape a
# servo's output near its goal (ROBOTIS AX-12A e-manual, control table 26..29, 34, 48). The
# driver writes a preset to every servo at run time (its `compliance` parameter, or the six
# register parameters one by one); the simulator's servo law (oal_sim.world) and the mock servo
# honour the same registers; the controller may choose a preset with each gait request.
#
# The output law (docs/compliance.md): no torque within the margin of the goal; beyond it the
# torque jumps to the punch and rises linearly over the slope to the torque limit; the CW
# registers act when the servo drives clockwise (decreasing ticks), the CCW ones counter-clockwise.
#   *_compliance_margin  0..255 ticks (0.29 deg)        factory 1
#   *_compliance_slope   2..128 ticks; the servo uses 2, 4, 8, 16, 32, 64 or 128 (the power of
#                        two at or below the value, e-manual step table)   factory 32
#   punch                32..1023, minimum output beyond the margin, /1023 of max torque   factory 32
#   torque_limit         0..1023, output limit, /1023 of max torque (stall torque)        factory 1023
#
# Every preset names all six registers. Names: [a-z0-9_]+.
presets:
  # the control table's factory values (what a servo has after power-up)
  default: {cw_compliance_margin: 1, ccw_compliance_margin: 1, cw_compliance_slope: 32,
            ccw_compliance_slope: 32, punch: 32, torque_limit: 1023}
  # as stiff as the servo's position loop goes: no margin, the shortest slope
  stiff: {cw_compliance_margin: 0, ccw_compliance_margin: 0, cw_compliance_slope: 8,
          ccw_compliance_slope: 8, punch: 32, torque_limit: 1023}
  # bilateral compliance for travelling waves among posts ("mechanical intelligence", Wang et al.
  # 2023, arXiv 2304.08652: a body that gives way at posts instead of jamming): the longest
  # slope (128 ticks = 37.5 deg to full torque) and half the torque, so a joint pressed by a post
  # yields at 0.75 N m instead of pushing the body off the ground's grip
  compliant: {cw_compliance_margin: 4, ccw_compliance_margin: 4, cw_compliance_slope: 128,
              ccw_compliance_slope: 128, punch: 32, torque_limit: 512}
  # softer still: a quarter of the torque; the wave itself may no longer be executed on free ground
  soft: {cw_compliance_margin: 8, ccw_compliance_margin: 8, cw_compliance_slope: 128,
         ccw_compliance_slope: 128, punch: 32, torque_limit: 256}
