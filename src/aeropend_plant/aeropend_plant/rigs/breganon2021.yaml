# Breganon et al. 2021, Sec. 2.1: two-propeller aeropendulum (IFPR Jacarezinho).
# Use with: ros2 run aeropend_plant plant --ros-args --params-file breganon2021.yaml
# Units: kg, m, N*m*s/rad, m/s^2. J is not a parameter: it follows from eq. 2.5.
/**:
  ros__parameters:
    rig:
      name: breganon2021
      model: two_propeller   # eq. 2.1 with J from eq. 2.5
      m1: 0.02       # rod mass
      m2: 0.295      # motor + propeller sets
      l1: 0.1465     # half rod length (rod is 2*l1 long)
      l2: 0.306      # pivot to propeller centre of mass
      mc: 0.045      # coupling cylinder mass
      r1: 0.02       # cylinder larger radius
      r2: 0.004      # cylinder smaller radius
      b: 0.0086      # viscous friction, identified from the free swing (Sec. 2.2)
      g: 9.81
      # gravity term of eq. 2.1 [N m]; 0: (m1 l1 + m2 l2) g = 0.9143 from the masses. The
      # identification's a2 = 33.257 (eq. 2.15) gives a2 J = 0.9379 (breganon-mismatch-*)
      k_g: 0.0
      # eq. 2.16: V(tau) = c3 tau^3 + c2 tau^2 + c1 tau + c0, highest power first.
      left_fit: [24.1725, -16.6195, 10.7176, 0.0839]
      right_fit: [33.1576, -28.5849, 13.5630, -0.05]
      # first-order thrust lag [s], a propeller's spin-up (issue 21; the plant integrates
      # it with the rod, model.Pendulum); 0: the paper's instant thrust
      motor_lag: 0.0
