# Two-section TR07-like vehicle: two TR08-like end sections coupled nose to tail, no mid section.
# Format: maglev_vehicle_topology/1; every type (springs, magnets, chassis, car bodies, sections)
# comes from tr08_3sections.yaml via `extends`, so only the train's composition and its check
# values are stated here. Result: 2 + 8 + 16 = 26 bodies, 52 DOF, 2 x (7 x 2 + 3) = 34 half magnets.
# Tags: [P] paper, [S] public source, [D] derived, [E] engineering estimate.
# The real TR07 (de.wikipedia "Transrapid 07") is about 51.7 m long with two sections; this file
# keeps the TR08-like section geometry (28.164 m each) instead, so that the only change against the
# default is the composition - it exercises the generic assembler, it is not a TR07 data set.
extends: tr08_3sections.yaml
format: maglev_vehicle_topology/1
name: TR07-like, 2 sections (TR08-like end sections)
length_m: 56.328                    # [D] 2 x 28.164 m
empty_mass_kg: 102000.0             # [D] 2 x (34.5 t car body + 4 x 2.0 t chassis + 7 x 1.0 t + 1.5 t magnets)
default_payload_factor: 0.2         # [E] TR07 payload ratio about 20 % [S]
sections: [end_front, end_rear]
