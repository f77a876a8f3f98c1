# Runtime swap on the two-propeller rig: H-infinity (published K) -> switched (LMI design
# for breganon2021 at theta0 = pi/4) at t = 5 s and back at t = 15 s, bumpless transfer.
name: breganon-swap
description: breganon2021, hinf -> switched at 5 s -> hinf at 15 s, bumpless transfer
rig: breganon2021
duration: 20.0
controller: [hinf, switched]
nodes:
  plant: {rate_hz: 1000.0, substeps: 10}
  motor: {allocation: differential, v_min: 0.0, v_max: 24.0}
  reference: {times: [1.0, 10.0], values: [0.7853981633974483, 1.0471975511965976], initial: 0.0}
  hinf: {design: published, bumpless: true}
  switched: {gains: designed, theta0: 0.7853981633974483, bumpless: true}
  selector: {active_controller: hinf, switch_times: [5.0, 15.0], switch_to: [switched, hinf]}
metrics: {kind: swap, switch_times: [5.0, 15.0]}
paper: {}
