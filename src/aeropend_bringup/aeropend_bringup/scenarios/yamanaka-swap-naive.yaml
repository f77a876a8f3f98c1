# Runtime swap on the counterweight rig: H-infinity (central, gamma = 1, for yamanaka2024)
# -> switched (published gains, u0 nominal, hysteresis 0.01: without it the law's own
# chatter, 0.03 N m peak to peak at r = 0.349, is larger than any bump) at t = 5 s and
# back at t = 15 s, naive switch (bumpless off).
name: yamanaka-swap-naive
description: yamanaka2024, hinf -> switched at 5 s -> hinf at 15 s, naive switch (bumpless off)
rig: yamanaka2024
duration: 20.0
controller: [hinf, switched]
nodes:
  plant: {rate_hz: 1000.0, substeps: 10, initial_angle: 0.349}
  motor: {allocation: passthrough}
  reference: {times: [10.0], values: [0.5235], initial: 0.349}
  hinf: {design: central, bumpless: false}
  switched: {gains: published, hysteresis: 0.01, bumpless: false}
  selector: {active_controller: hinf, switch_times: [5.0, 15.0], switch_to: [switched, hinf], bumpless: false}
metrics: {kind: swap, switch_times: [5.0, 15.0]}
paper: {}
