# The paper's two-drone flight (fig_exp), in simulation: two Paparazzi AR Wings at 16 m/s
# nominal, initially flying in formation, commanded to two parallel lines 175 m apart. The
# drone that ends up ahead oscillates (A capped in software at 20 m) until they are abreast.
# Crosswind of 3-4 m/s and airspeed differences made the flown ground speed vary 12.8-19.2 m/s.
name: paper_flight_2
description: Paper fig_exp, two drones, lines 175 m apart, crosswind, published law.
home: {lat_deg: 37.1773, lon_deg: -3.5986, alt_m: 720.0}  # Ciudad de la Alhambra club, Granada

drones:
  - id: 1
    path: {type: line, origin_m: [0, 0], heading_rad: 0}
    initial: {x_m: 0.0, y_m: 0.0, heading_rad: 0.0}
    airspeed_offset_mps: 0.1
  - id: 2
    path: {type: line, origin_m: [0, 175], heading_rad: 0}
    initial: {x_m: 0.0, y_m: 30.0, heading_rad: 0.0}   # in formation 30 m abeam of drone 1
    airspeed_offset_mps: -0.1

graph:
  edges: [[1, 2]]

gains:
  v_mps: 16.0
  w_radps: 0.6
  k_e_per_s: 0.18
  k_n_radps: 1.0
  omega_max_radps: 0.5           # ~40 deg bank at 16 m/s (g tan(bank) / v)
  amplitude:
    law: k_a
    k_a: 1.35
    a_max_m: 20.0                # software limit of the flight (A(epsilon) would be 26.7 m)
  consensus:
    law: paper
    slope_mps_per_m: 0.05        # flown (the caption's k_u = 0.06 is not what ran)
    window_periods: 1.0

sim:
  dt_s: 0.01
  duration_s: 150.0
  seed: 0
  integrator: rk4
  omega_limit_radps: 0.5
  wind: {east_mps: 0.0, north_mps: 3.5, gust_std_mps: 0.8, gust_tau_s: 4.0}  # crosswind, shared gusts
