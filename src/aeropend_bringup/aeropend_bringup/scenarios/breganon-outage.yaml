# Issue 21: the pi step of Fig. 9 (the paper's actuator, its dead band included), then both
# motors off for 1 s at the top (motor outage: [11, 12] s: the applied torque is 0, which
# the controllers' anti-windup sees), then back. Published K (eq. 3.18).
name: breganon-outage
description: pi step at t = 1 s, both motors off from 11 to 12 s, published H-infinity K
rig: breganon2021
duration: 30.0
controller: hinf
nodes:
  plant: {rate_hz: 1000.0, substeps: 10}
  motor: {allocation: differential, v_min: 0.0, v_max: 24.0, outage: [11.0, 12.0]}
  reference: {times: [1.0], values: [3.141592653589793], initial: 0.0}
  hinf: {design: published, rate_hz: 1000.0, discretization: tustin}
metrics: {kind: step, t_step: 1.0, band: 0.02}
paper: {}
