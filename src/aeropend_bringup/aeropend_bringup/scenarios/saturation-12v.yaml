# The pi step of Fig. 9 with a 12 V supply: the left motor saturates (it needs ~16.2 V).
name: saturation-12v
description: pi step at t = 1 s, published K, motor voltages clamped to [0, 12] V
rig: breganon2021
duration: 10.0
controller: hinf
nodes:
  plant: {rate_hz: 1000.0, substeps: 10}
  motor: {allocation: differential, v_min: 0.0, v_max: 12.0}
  reference: {times: [1.0], values: [3.141592653589793], initial: 0.0}
  hinf: {design: published, rate_hz: 1000.0, discretization: tustin}
metrics: {kind: step, t_step: 1.0, band: 0.02}
paper: {}
