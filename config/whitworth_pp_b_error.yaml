# Sensitivity (paper §V.B.1, Fig. 5): pole placement with b̄ = b + 0.5·b·ζ(t).
# Paper §V.B: Whitworth simulation, slider m6 = 1 kg, no disturbance, reference
# eq. 26 r = -0.2 - 0.2·sin(πt) m for 10 s. The plant is the whole mechanism
# (config/rig/whitworth_sim.yaml, docs/mechanisms.md), not the design model.
experiment: {name: whitworth_pp_b_error, duration_s: 10.0}
loop: {rate_hz: 1000, realtime: false}
slider: {mass_kg: 1.0, gravity: false}           # design model m6·ẍ = u (eq. 25)
trajectory:                                        # eq. 26
  type: sine
  offset_m: -0.2
  amplitude_m: -0.2
  frequency_hz: 0.5
  blend_s: 1.0
estimator: {type: observer, bandwidth_hz: 30.0}
controller:
  type: pole_placement
  wn2: 15.0
  zeta: 1.0
  b_error: {relative_std: 0.5, seed: 1}
compensator: {type: constant, rho_hat_m_per_rad: 1.0, mapping: divide}   # ρx at mid-stroke
actuator: {newton_metres_per_volt: 0.4, max_volts: 10.0}                  # = amp gain × Kt
safety:
  x_min_m: -0.45                 # stroke -0.501 ... 0.101 m; reference -0.4 ... 0.0 m
  x_max_m: 0.05
  max_following_error_m: 0.05
  max_velocity_m_s: 2.0          # the reference peaks at 0.63 m/s
  stop_policy: zero              # horizontal slider: nothing falls
log: {dir: logs}
driver:
  type: loopback
  mechanism: whitworth
  substep_s: 0.0005            # two RK4 steps per 1 ms tick
  geometry:
    r1_m: 0.1344               # O4 -> O2; sets rho_x = 1.000 m/rad at mid-stroke
    r2_m: 0.2                  # crank
    r4_m: 0.3                  # O4 -> coupler pin B: stroke ~ 2*r4 = 0.60 m
    r5_m: 0.6                  # coupler
    h_m: 0.05                  # slider line 5 cm above O4
    x_offset_m: -0.7972        # stroke -0.5014 ... 0.1014 m, centred on the reference's -0.2
  links:
    gravity_m_s2: 0.0          # the shaper lies flat: no link weight reaches the crank
    crank: {mass_kg: 0.4, com_m: 0.0, inertia_kg_m2: 0.01}   # balanced; gearmotor included
    block: {mass_kg: 0.05, inertia_kg_m2: 2.0e-5}
    slotted_link: {mass_kg: 0.3, com_m: 0.1, inertia_kg_m2: 3.0e-3}
    coupler: {mass_kg: 0.15, com_m: 0.3, inertia_kg_m2: 4.5e-3}
    slider: {mass_kg: 1.0}     # the paper's m6
  friction: {}                 # the paper's simulation has no disturbance
  motor:
    amplifier_gain_a_per_v: 0.5
    torque_constant_nm_per_a: 0.8   # at the crank, gearing included: 0.4 N*m/V in all
  dac: {quantise: true, counts_per_volt: 819.1, max_count: 8191}
  encoder:
    counts_per_m: 47244.09     # the paper's strip: 300 lines/inch x4
    crank_counts_per_rev: 4096 # for the jacobian compensator
  initial:
    x_m: -0.2                  # r(0) of eq. 26, on the rising arc (rho_x > 0)
