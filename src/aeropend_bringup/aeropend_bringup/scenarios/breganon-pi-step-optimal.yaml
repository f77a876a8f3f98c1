# The pi step of Fig. 9 with the gamma-optimal H-infinity design instead of eq. 3.18.
name: breganon-pi-step-optimal
description: pi step at t = 1 s, gamma-optimal H-infinity K synthesized at start-up
rig: breganon2021
duration: 10.0
controller: hinf
nodes:
  plant: {rate_hz: 1000.0, substeps: 10}
  motor: {allocation: differential, v_min: 0.0, v_max: 24.0}
  reference: {times: [1.0], values: [3.141592653589793], initial: 0.0}
  hinf: {design: optimal, rate_hz: 1000.0, discretization: tustin}
metrics: {kind: step, t_step: 1.0, band: 0.02}
paper: {}
