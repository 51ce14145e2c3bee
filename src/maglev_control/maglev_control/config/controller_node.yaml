# Offset-free MPC per half magnet (maglev_control/mpc.py), one instance per group of half magnets.
# Tags: [P] paper, [S] public source, [D] derived, [E] estimate (engineering choice).
# The paper gives no controller numbers (its ref. [14]); everything here is [E]/[D], chosen on a
# point-mass half magnet (m = 3059 kg = 30 kN / g, ideal magnet F = k i^2/s^2, i0 = 25 A at 10 mm,
# L_d = 0.96 H, R = 1 ohm, u_max = 400 V), see scripts/control_design_report.py.
# Tuning knobs:
#   bandwidth   ~ (q_gap / r_voltage)^(1/6)          (Butterworth-like LQR pole pattern)
#   damping     q_gap_rate adds a real pole near sqrt(q_gap/q_gap_rate) rad/s and turns the
#               complex pair into zeta ~ 0.7
#   integral action speed: obs_proc_sigma_disturbance_mps2 (larger = faster disturbance estimate)
#   the horizon only matters while constraints are active (terminal cost = DARE => MPC = LQR)
controller_node:
  ros__parameters:
    Ts_s: 0.001                 # [E] controller sample time; EMS gap loops run at 1 kHz and above (parameters.md), = co-sim macro step
    horizon: 20                 # [E] 20 ms prediction, ~ the settling time of the 25 Hz loop; only active constraints make it matter
    q_gap: 1.0e+8                # [E] 1/m^2: Bryson weight, 1/(0.1 mm)^2
    q_gap_rate: 3.0e+3           # [E] s^2/m^2: damping; with q_gap/r_voltage this gives LQR poles 25.3 Hz (real) and 36.1 Hz (zeta 0.61), -3 dB gap bandwidth 25.3 Hz on the point-mass model
    q_current: 0.0              # [E] 1/A^2: no current weight; the current is shaped through the voltage weight
    r_voltage: 1.0e-6           # [E] 1/V^2: Bryson weight, 1/(1000 V)^2; q_gap/r_voltage sets the ~25 Hz gap bandwidth
    current_min_a: 0.0          # [D] the chopper drives the current only one way: i >= 0 over the horizon
    gap_window_enable: false    # [E] hard gap window over the horizon; off by default (a hard state constraint can make the QP infeasible -> fallback)
    gap_min_m: 0.004            # [E] lower end of the safe gap window (parameters.md: about 3-20 mm)
    gap_max_m: 0.018            # [E] upper end of the safe gap window
    obs_use_acceleration: true  # [E] use the GMU accelerometer as a measurement of the modelled gap acceleration (rail acceleration lumped into its noise)
    obs_sigma_gap_m: 1.0e-5     # [E] gap sensor noise, 10 um
    obs_sigma_current_a: 0.05   # [E] current sensor noise
    obs_sigma_accel_mps2: 0.5   # [E] accelerometer noise incl. the unmodelled rail acceleration of a smooth guideway
    obs_proc_sigma_gap_rate_mps: 1.0e-4      # [E] per-sample gap-rate process noise (unmodelled forces, ~0.1 m/s^2 over 1 ms)
    obs_proc_sigma_current_a: 0.01           # [E] per-sample current process noise (chopper ripple, model error)
    obs_proc_sigma_disturbance_mps2: 0.05    # [E] per-sample random-walk step of the disturbance acceleration: sets how fast load changes are integrated out
    qp_mode: auto               # [E] auto: use the exact unconstrained optimum when it is feasible, OSQP otherwise; always: OSQP every step
    osqp_eps_abs: 1.0e-6        # [E] OSQP absolute tolerance (scaled cost O(1); variables in V)
    osqp_eps_rel: 1.0e-6        # [E] OSQP relative tolerance
    osqp_max_iter: 4000         # [E] OSQP iteration limit; reaching it counts as a failure -> saturated-LQR fallback
    osqp_polishing: true        # [E] polish the active set: makes the solution accurate to ~1e-9 when it succeeds
    osqp_rho: 0.1               # [E] OSQP ADMM step (default); adaptive rho every 25 iterations (fixed for determinism)
    groups: per-section         # [E] per-section (3 groups) | per-magnet | all | "<group size>"
