# Yamanaka et al. 2024, Table 1: one propeller with a counterweight.
# Nominal values, then the uncertainty intervals printed above eq. 7 as [min, max].
# Units: kg, m, kg*m^2, N*m*s/rad, rad, N*m.
/**:
  ros__parameters:
    rig:
      name: yamanaka2024
      model: counterweight   # eq. 1
      L1: 0.20185    # pivot to centre of mass of rod + motor + propeller
      L2: 0.08548    # pivot to centre of mass of the counterweight
      m1: 0.11827    # rod + motor + propeller
      m2: 0.10859    # counterweight
      I: 0.0065      # total moment of inertia (Table 1 rounds it)
      b: 0.0098
      g: 9.81
      theta0: 0.5236 # operating point of the linearization (eq. 3)
      tau_max: 0.3   # largest thrust torque of the single propeller (not in the paper)
      L1_range: [0.1817, 0.2220]
      L2_range: [0.0769, 0.0940]
      m1_range: [0.1065, 0.1301]
      m2_range: [0.0977, 0.1194]
      I_range: [0.0058, 0.0071]
      b_range: [0.0088, 0.0108]
      # first-order thrust lag [s], a propeller's spin-up (issue 21; the plant integrates
      # it with the rod, model.Pendulum); 0: the paper's instant thrust
      motor_lag: 0.0
