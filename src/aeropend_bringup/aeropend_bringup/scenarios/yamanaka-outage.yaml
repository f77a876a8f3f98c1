# Issue 21: the switched law's anti-windup. Yamanaka 2024's rig and published gains (eq. 15),
# u0 nominal; the reference steps to 0.5235 rad at 10 s, as the eq. 17 profile does, and the
# motor is off from 15 to 16 s (outage: the applied torque is 0). The rod falls; the integral
# state would wind up over the outage, and conditional integration (anti_windup, on by
# default) stops it. With anti_windup:=false the rod overshoots far past the reference.
name: yamanaka-outage
description: Yamanaka 2024 rig, published switched gains, step to 0.5235 rad at 10 s, motor off from 15 to 16 s
rig: yamanaka2024
duration: 20.0
controller: switched
nodes:
  plant: {rate_hz: 1000.0, substeps: 10, initial_angle: 0.349}
  motor: {allocation: passthrough, outage: [15.0, 16.0]}
  reference: {times: [10.0], values: [0.5235], initial: 0.349}
  switched: {gains: published, u0_source: nominal, rate_hz: 1000.0, hysteresis: 0.0}
metrics: {kind: step, t_step: 10.0, band: 0.02}
paper: {}
