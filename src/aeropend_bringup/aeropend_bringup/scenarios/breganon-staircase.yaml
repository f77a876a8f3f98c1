# Breganon 2021 Sec. 4, Fig. 10: pi/6 ... pi at t = 10 ... 60 s, published K.
name: breganon-staircase
description: Breganon 2021 Fig. 10 - staircase pi/6 ... pi at t = 10 ... 60 s, published K
rig: breganon2021
duration: 70.0
controller: hinf
nodes:
  plant: {rate_hz: 1000.0, substeps: 10}
  motor: {allocation: differential, v_min: 0.0, v_max: 24.0}
  reference:
    times: [10.0, 20.0, 30.0, 40.0, 50.0, 60.0]
    values: [0.5235987755982988, 1.0471975511965976, 1.5707963267948966, 2.0943951023931953, 2.6179938779914944, 3.141592653589793]
    initial: 0.0
  hinf: {design: published, rate_hz: 1000.0, discretization: tustin}
metrics: {kind: profile, band: 0.02}
paper: {}
