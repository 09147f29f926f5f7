# Inverted Whitworth, sliding mode, pole λ = 5 (C = [0.00225, 0.00045]), K = 0.0045 > F = 0.0044 (paper §VI).
# Paper §VI: inverted Whitworth experiment, design model eq. 33 (m = 4.5e-4 kg,
# b = 2222.22, d = -9.81), reference eq. 30 y = -0.22 + 0.03·sin(πt/2) m. The plant
# is the whole mechanism with friction (config/rig/inverted_whitworth_sim.yaml).
experiment: {name: inverted_whitworth_smc, duration_s: 20.0}
loop: {rate_hz: 1000, realtime: false}
slider: {mass_kg: 4.5e-4, gravity: true}          # m5·ÿ + m5·g = u (eq. 29)
trajectory:                                        # eq. 30
  type: sine
  offset_m: -0.22
  amplitude_m: 0.03
  frequency_hz: 0.25
  blend_s: 1.0
estimator: {type: observer, bandwidth_hz: 20.0}
controller: {type: sliding_mode, pole: 5.0, gain: 0.0045, boundary_layer: 0.0}
compensator: {type: constant, rho_hat_m_per_rad: 0.1, mapping: divide}   # the paper's ρ̂x
actuator: {newton_metres_per_volt: 0.02, max_volts: 10.0}             # = amp gain × Kt
safety:
  x_min_m: -0.30                 # stroke -0.537 ... 0.097 m; reference -0.25 ... -0.19 m
  x_max_m: -0.14
  max_following_error_m: 0.02
  max_velocity_m_s: 0.5          # the reference peaks at 0.047 m/s
  stop_policy: hold              # a vertical slider falls on zero: ramp to rest, hold, then zero
  hold_s: 1.0
  hold_decel_m_s2: 0.5
log: {dir: logs}
driver:
  type: loopback
  mechanism: inverted_whitworth
  substep_s: 0.0005
  geometry:
    r1_m: 0.02                 # O4 -> O2 (horizontal)
    r2_m: 0.025                # crank
    r4_m: 0.315                # O4 -> B, 0.9 r5: rho_y = 0.286 m/rad at mid-stroke
    r5_m: 0.35                 # coupler
    h_m: -0.015                # the slider's vertical line, just left of O4
    y_offset_m: -0.5682        # stroke -0.5366 ... 0.0966 m, centred on -0.22
  links:
    gravity_m_s2: 9.81
    crank: {mass_kg: 0.05, com_m: -0.02155, inertia_kg_m2: 8.0e-6}   # com: V'(q_mid)
    block: {mass_kg: 0.003, inertia_kg_m2: 5.0e-8}
    slotted_link: {mass_kg: 0.01, com_m: 0.12141, inertia_kg_m2: 9.35e-5}  # com: flat V'
    coupler: {mass_kg: 0.01, com_m: 0.0333, inertia_kg_m2: 1.02e-4}     # com: flat gain
    slider: {mass_kg: 0.00989}  # tunes M(q_mid) = rho_y/(b*rho_hat) = 1.286e-3 kg*m^2
  friction:                    # "the prototype presents friction" (paper §VI)
    slider_viscous_n_s_per_m: 0.01
    slider_coulomb_n: 0.002
    crank_viscous_nm_s_per_rad: 1.0e-4
    crank_coulomb_nm: 1.0e-4
  motor:
    amplifier_gain_a_per_v: 0.1
    torque_constant_nm_per_a: 0.2   # 0.02 N*m/V: the weight is held at ~2.2 V
  dac: {quantise: true, counts_per_volt: 819.1, max_count: 8191}
  encoder:
    counts_per_m: 47244.09
    crank_counts_per_rev: 4096
  initial:
    x_m: -0.22                 # y(0) of eq. 30, on the rising arc (rho_y > 0)
