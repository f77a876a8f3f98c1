# Breganon 2021's own numbers disagree about gravity: the plant takes the identified
# a2 = 33.257 (eq. 2.15), k_g = a2 J = 0.93799 N m; the controller's feedback linearization
# takes the masses, (m1 l1 + m2 l2) g = 0.91429 N m (eq. 2.1). Both propellers idle at
# 0.01 N m (no dead band: integral action hunts across it; the published K fails the same
# way with or without it).
name: breganon-mismatch-gravity
description: pi step at t = 1 s, plant gravity from the identified a2 (2.6 % above the masses'), published K
rig: breganon2021
duration: 60.0
controller: hinf
nodes:
  plant: {rate_hz: 1000.0, substeps: 10, rig.k_g: 0.93799063}
  motor: {allocation: differential, v_min: 0.0, v_max: 24.0, idle_torque: 0.01}
  reference: {times: [1.0], values: [3.141592653589793], initial: 0.0}
  hinf: {design: published, rate_hz: 1000.0, discretization: tustin}
metrics: {kind: step, t_step: 1.0, band: 0.02}
paper: {}
