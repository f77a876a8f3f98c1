# Yamanaka 2024 Sec. 4, Figs. 3-4: the eq. 17 reference with the published gains (eq. 15),
# u0 nominal, on the nonlinear counterweight rig, 1 kHz, from theta(0) = 0.
name: yamanaka-profile-nominal
description: Yamanaka 2024 eq. 17 profile, published switched gains, u0 nominal
rig: yamanaka2024
duration: 50.0
controller: switched
nodes:
  plant: {rate_hz: 1000.0, substeps: 10, initial_angle: 0.0}
  motor: {allocation: passthrough}
  reference: {times: [10.0, 20.0, 30.0, 40.0], values: [0.5235, 0.349, 0.5235, 0.349], initial: 0.349}
  switched: {gains: published, u0_source: nominal, rate_hz: 1000.0, hysteresis: 0.0}
metrics: {kind: profile, band: 0.02}
paper: {}
