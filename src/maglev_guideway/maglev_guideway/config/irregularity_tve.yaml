# Built geometry of a TVE-like concrete guideway (maglev_guideway.irregularity; docs/guideway.md).
# Tags: [P] paper, [S] public source, [D] derived, [E] estimate.
# The paper's beams are plane (section II); these values are estimates of a real, well-kept one.
# Use: maglev run --irregularity tve [--irregularity-seed N], or --irregularity FILE.yaml.
irregularity:
  seed: 1                           # [E] any integer: the guideway "as built"
  # unevenness: the German high-speed track PSD form S = A Wc^2 / ((W^2 + Wr^2)(W^2 + Wc^2)) [S]
  # (ORE B176 "low disturbance": A = 4.032e-7 m rad, Wc = 0.8246 rad/m, Wr = 0.0206 rad/m);
  # a maglev stator plane is smoother than a rail track at 5-100 m (Shi et al. 2014, J. Zhejiang
  # Univ. Sci. A 15(6):385 [S]), so A is a tenth of the track's: sigma = 0.74 mm over 1-100 m [E]
  psd_A_m_rad: 4.032e-8             # [E] a tenth of ORE B176 low-disturbance [S]
  psd_omega_c_rad_m: 0.8246         # [S] ORE B176
  psd_omega_r_rad_m: 0.0206         # [S] ORE B176
  wavelength_min_m: 1.0             # [E] shorter ones are averaged out by a 1.5 m half magnet
  wavelength_max_m: 100.0           # [E] longer ones the levitation follows quasi-statically
  n_harmonics: 400                  # [E] spectral representation: one harmonic per log bin
  sample_m: 0.05                    # [E] 20 samples per shortest wavelength (Hermite)
  pillar_settlement_std_m: 0.0005   # [E] settlements left after bearing adjustment
  beam_offset_std_m: 0.0001         # [E] steps at the beam joints (stator-pack tolerance order)
  camber_m: 0.0                     # [E] mean residual pre-camber (self-weight cambered out [P])
  camber_std_m: 0.0005              # [E] scatter of the residual camber
  thermal_gradient_k: 0.0           # [E] night / overcast; a sunny day: 10 K (EN 1991-1-5, box girder) [S]
  thermal_expansion_1_k: 1.0e-5     # [S] concrete, EN 1992-1-1 3.1.3
  girder_depth_m: 2.0               # [E] depth of a 24.8 m concrete guideway girder
