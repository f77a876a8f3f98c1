# The staircase of Fig. 10 under both: plant gravity from the identified a2 (as in
# breganon-mismatch-gravity) and a 0.005 N m torque disturbance from t = 0 (as in
# breganon-torque-bias); both propellers idle at 0.01 N m.
name: breganon-staircase-mismatch-integral
description: staircase pi/6 ... pi at t = 10 ... 60 s, gravity mismatch and 0.005 N m bias, integral H-infinity (ours)
rig: breganon2021
duration: 70.0
controller: hinf
nodes:
  plant: {rate_hz: 1000.0, substeps: 10, rig.k_g: 0.93799063, disturbance_times: [0.0], disturbance_values: [0.005]}
  motor: {allocation: differential, v_min: 0.0, v_max: 24.0, idle_torque: 0.01}
  reference:
    times: [10.0, 20.0, 30.0, 40.0, 50.0, 60.0]
    values: [0.5235987755982988, 1.0471975511965976, 1.5707963267948966, 2.0943951023931953, 2.6179938779914944, 3.141592653589793]
    initial: 0.0
  hinf: {design: integral, rate_hz: 1000.0, discretization: tustin}
metrics: {kind: profile, band: 0.02}
paper: {}
