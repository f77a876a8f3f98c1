# Issue 21: breganon-pi-step with a 50 ms first-order thrust lag (plant rig.motor_lag; the
# controllers do not know of it). The published K's loop at the top is then marginal (phase
# margin 0.55 deg there: aeropend design hinf --motor-lag 0.05): it overshoots far more and
# swings slowly about pi instead of settling.
name: breganon-pi-step-lag
description: Breganon 2021 Fig. 9 pi step, published K, the propellers' thrust lagging 50 ms
rig: breganon2021
duration: 10.0
controller: hinf
nodes:
  plant: {rate_hz: 1000.0, substeps: 10, rig.motor_lag: 0.05}
  motor: {allocation: differential, v_min: 0.0, v_max: 24.0}
  reference: {times: [1.0], values: [3.141592653589793], initial: 0.0}
  hinf: {design: published, rate_hz: 1000.0, discretization: tustin}
metrics: {kind: step, t_step: 1.0, band: 0.02}
paper: {}
