# Coarse physical magnet model (paper sec. IV; one ODE per half magnet), read by
# maglev_vehicle.magnet_params.MagnetParams.from_yaml.  Tags: [P] paper, [S] public source,
# [D] derived, [E] estimate.  See /shared/reference/parameters.md "Magnet".
#
# Lumping [E]: a half magnet of the 2D model stands for the left AND right physical half magnet,
# coils in series: current = physical coil current, resistance / voltage bound / flux linkage = 2x
# the physical ones.  Equivalent circuit: two gap faces in series, each of poles/2 poles
# (area A = poles/2 * pole_area_m2), driven by N = 2 * turns_per_pole turns; ideal laws
# F = mu0 N^2 A i^2/(4 s^2), L = mu0 N^2 A/(2 s).
vehicle_node:
  ros__parameters:
    magnet:
      # --- effect switches (studies); false = effect removed ---
      saturation: true      # [E] nonlinear iron B-H law; false = ideal iron (no iron reluctance)
      fringing: true        # [E] edge permeances of the pole faces
      leakage: true         # [E] pole-flank leakage permeance parallel to the gap branch
      eddy_currents: true   # [E] shorted-turn eddy path, magnetic voltage drop G_e dPhi/dt
      # --- iron B-H law, Modelica.Magnetic.FluxTubes approximation, electrical sheet ---
      mu_i: 500.0           # [S] initial relative permeability (MSL FluxTubes ElectricSheet)
      b_mu_max_t: 0.7       # [S] flux density of maximum permeability, T (MSL FluxTubes)
      c_a: 24000.0          # [S] shape coefficient (MSL FluxTubes)
      c_b: 9.38             # [S] shape coefficient (MSL FluxTubes)
      n_exp: 9.6            # [S] saturation exponent (MSL FluxTubes)
      # --- numerics ---
      eddy_reference_gap_m: 0.010   # [P] nominal gap s_des = 10 mm, where eddy_time_constant_s is defined
      gap_clip_min_m: 0.001         # [E] gap is clipped below 1 mm (contact; keeps 1/s finite)
      gap_clip_max_m: 0.040         # [E] gap is clipped above 40 mm (magnet dropped; 2x the 20 mm window)
      standard:
        poles: 6                    # [E] 12 poles per 3.1 m standard magnet, 6 per half magnet (parameters.md)
        pole_area_m2: 0.03          # [E] effective pole face per lumped pole (left+right, stator slotting included), parameters.md
        turns_per_pole: 200         # [E] 1200 turns per physical half magnet (parameters.md: ~1000); N = 400 [D]
                                    #     chosen for i0 = 26-29 A at 30-37 kN (design window 20-30 A)
        resistance_ohm: 1.2         # [E] 2 x 0.6 Ohm per physical half magnet (Al winding ~45 mm^2, ~1 km); copper loss ~1 kW
        u_max_v: 900.0              # [D] 2 sides in series x 450 V chopper [E] (DC link 300-450 V).  Trade-off:
                                    #     dF/dt ~ u i0/s, so 900 V x 26 A gives 1.8 MN/s = 30 kN in 17 ms;
                                    #     450 V on the lumped coil would need 35 ms (too slow for 600 km/h)
        iron_path_length_m: 0.6     # [E] pole cores 2x0.1 m + back yoke 0.26 m + stator path ~0.15 m
        iron_area_ratio: 0.9        # [E] core section / pole face (pole shoes overhang the cores a little);
                                    #     B_iron 0.9-1.0 T at 30-37 kN, below the knee (~1.2 T) of this B-H law
        fringe_edge_length_m: 0.6   # [E] fringing edge per lumped pole (about half of the two physical perimeters; flanks next to neighbour poles and stator edges fringe less)
        fringe_reach_m: 0.02        # [E] flank height feeding the fringe field; +12 % permeance at 10 mm, +18 % at 20 mm
        leakage_length_m: 0.225     # [E] P_sigma/(mu0 poles/2) ~ flank height 0.1 m x width 0.2 m / 0.09 m spacing;
                                    #     leakage flux 15 % of the pole-face gap flux at 10 mm (13 % with
                                    #     fringing), 30 % at 20 mm (EMS magnets: 10-25 % at nominal gap)
        eddy_time_constant_s: 0.002 # [E] solid pole cores / back yoke; few ms typical of EMS magnets
                                    #     (G_e = tau_e * 2 s_ref/(mu0 A) = 354 S [D]; small-signal 2.2 ms at 30 kN)
        pole_pitch_m: 0.258         # [E] parameters.md: 12 poles of 258 mm = 3.096 m; fine model only (pole x)
      # Bow magnet [P]: longer than a standard magnet, three half-magnet forces.  [E]: three thirds
      # built like a standard half magnet (18 poles, ~4.65 m); its own set so that studies can change it.
      bow:
        poles: 6                    # [E] 6 poles per third (18 per bow magnet: longer, paper)
        pole_area_m2: 0.03          # [E] same pole geometry as the standard magnet
        turns_per_pole: 200         # [E] same pole coils as the standard magnet; N = 400 [D]
        resistance_ohm: 1.2         # [D] same coils as the standard half magnet
        u_max_v: 900.0              # [D] same chopper as the standard magnet
        iron_path_length_m: 0.6     # [E] same pole-pair geometry
        iron_area_ratio: 0.9        # [E] same pole-pair geometry
        fringe_edge_length_m: 0.6   # [E] same pole geometry
        fringe_reach_m: 0.02        # [E] same pole geometry
        leakage_length_m: 0.225     # [E] same pole geometry
        eddy_time_constant_s: 0.002 # [E] same pole geometry
        pole_pitch_m: 0.258         # [E] same pole geometry: 6 x 0.258 m = 1.548 m, a third of 4.644 m
