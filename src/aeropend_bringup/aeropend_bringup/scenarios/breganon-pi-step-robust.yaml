# Breganon 2021 Sec. 4, Fig. 9: pi step at t = 1 s, published K (eq. 3.18), nonlinear model.
name: breganon-pi-step-robust
description: Breganon 2021 Fig. 9 - pi step at t = 1 s, robust H-infinity (issue 21), 1 kHz
rig: breganon2021
duration: 10.0
controller: hinf
nodes:
  plant: {rate_hz: 1000.0, substeps: 10}
  motor: {allocation: differential, v_min: 0.0, v_max: 24.0}
  reference: {times: [1.0], values: [3.141592653589793], initial: 0.0}
  hinf: {design: robust, rate_hz: 1000.0, discretization: tustin}
metrics: {kind: step, t_step: 1.0, band: 0.02}
paper: {}
