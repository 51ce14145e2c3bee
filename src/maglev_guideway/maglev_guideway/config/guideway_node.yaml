# Guideway: one TVE first-generation concrete beam, repeated by moving system boundaries.
# Tags: [P] paper, [S] public source, [D] derived, [E] estimate.
# Calibration (see maglev_guideway/params.py and shared/reference/parameters.md):
#   1. vehicle mass per length q_v                     -> chosen first
#   2. mu = q_v * delta_self / delta_vehicle            -> quasi-static vehicle deflection ~6 mm
#   3. EI/mu from f1 = 6 Hz and delta_self = 8.6 mm; the two [P] values disagree by 1.76 % in EI/mu,
#      so EI/mu = r_f^(1/3) * r_delta^(2/3), which makes both relative errors equal
#      (closed form: f1 = 6.035 Hz, delta_self = 8.650 mm, both +0.58 %)
#   4. EI = E_factor * (EI/mu) * mu
guideway_node:
  ros__parameters:
    span_m: 24.768                      # [P] TVE beam span, simply supported on rigid pillars
    n_elements: 24                      # [P] Euler-Bernoulli elements (1.032 m each), 25 nodes
    first_frequency_target_hz: 6.0      # [P] first bending frequency
    self_weight_deflection_target_m: 0.0086   # [P] mid-span deflection under self-weight
    vehicle_deflection_target_m: 0.006  # [P] quasi-static mid-span deflection, beam fully covered by the vehicle
    vehicle_mass_per_length_kg_per_m: 2300.0  # [D] TR08 149.5 t [S] + 20 % payload [S] over 78.0 m [S]
    mu_kg_per_m: 0.0                    # [D] 0 = derive: mu = q_v * 8.6/6 = 3297 kg/m; > 0 overrides
    EI_over_mu_m4_per_s2: 0.0           # [D] 0 = compromise calibration (5.555e6 m^4/s^2); > 0 overrides
    EI_Nm2: 0.0                         # [D] 0 = E_factor * (EI/mu) * mu = 1.83e10 N m^2; > 0 overrides (E_factor still applies)
    E_factor: 1.0                       # [P] stiffness study E/E0: 0.75, 1.0, 1.25, 1.5
    damping_ratio: 0.01                 # [E] modal damping, EN 1991-2 lower limit for prestressed concrete, L >= 20 m
    n_modes: 3                          # [P] eigenmodes kept after modal reduction
    extra_behind: 0                     # [P] beams kept behind the rearmost force (0: vehicle dynamics only)
    train_length_m: 78.0                # [S] TR08, 3 sections; sizes the ring, eq. (6)-(7)
    gravity_m_per_s2: 9.80665           # [S] standard gravity (self-weight deflection only)
