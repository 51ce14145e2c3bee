# Five-section Shanghai-like TR08 vehicle: end, 3 x mid, end (the Shanghai airport line runs
# 5-section trains, de.wikipedia "Transrapid Shanghai" [S]).
# Format: maglev_vehicle_topology/1; all types come from tr08_3sections.yaml via `extends`.
# Result: 5 + 20 + 37 = 62 bodies, 124 DOF, 35 x 2 + 2 x 3 = 76 half magnets.
# Tags: [P] paper, [S] public source, [D] derived, [E] engineering estimate.
# Section geometry is the TR08-like default (end 28.164 m, mid 21.672 m), so the train is 121.3 m
# long; the real Shanghai sections are longer (train about 153 m) - a composition test, not a data set.
extends: tr08_3sections.yaml
format: maglev_vehicle_topology/1
name: Shanghai-like TR08, 5 sections (TR08-like sections)
length_m: 121.344                   # [D] 2 x 28.164 + 3 x 21.672 m
empty_mass_kg: 244500.0             # [D] 2 x 51.0 t (end sections) + 3 x 47.5 t (mid sections)
default_payload_factor: 0.2         # [E] as the default vehicle
sections: [end_front, mid, mid, mid, end_rear]
