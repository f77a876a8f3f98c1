# A constant 0.005 N m torque on the rod from t = 0 (an unmodelled friction offset, a cable,
# a miscalibrated motor); both propellers idle at 0.01 N m, as in breganon-mismatch-gravity.
name: breganon-torque-bias-robust
description: pi step at t = 1 s, 0.005 N m torque disturbance from t = 0, robust H-infinity (issue 21)
rig: breganon2021
duration: 60.0
controller: hinf
nodes:
  plant: {rate_hz: 1000.0, substeps: 10, disturbance_times: [0.0], disturbance_values: [0.005]}
  motor: {allocation: differential, v_min: 0.0, v_max: 24.0, idle_torque: 0.01}
  reference: {times: [1.0], values: [3.141592653589793], initial: 0.0}
  hinf: {design: robust, rate_hz: 1000.0, discretization: tustin}
metrics: {kind: step, t_step: 1.0, band: 0.02}
paper: {}
