# ROS 2 parameters of node vehicle_node (vehicle mechanics + magnets).
# Tags: [P] paper, [S] public source, [D] derived, [E] engineering estimate.
vehicle_node:
  ros__parameters:
    vehicle_file: tr08_3sections      # topology file: a name in maglev_vehicle/config/vehicles/ or a path [-]
    payload_factor: 0.2               # [-] payload = factor x empty vehicle mass, on the car bodies [E] TR07 payload ratio about 20 % [S]
    nominal_gap_m: 0.010              # [m] levitated equilibrium gap s_des [S] Transrapid nominal air gap 10 mm
    hold_stiffness_n_per_m: 1.0e9     # [N/m] per FAP, holds the magnets at a fixed gap for the suspension-frequency analysis [E] ~250 x the primary elastomer
    chopper_current_max_a: 75.0       # [A] chopper current limit per (lumped) half magnet [E] ~2.6 x the mean levitation current (28.6 A); the two-quadrant chopper also keeps i >= 0
