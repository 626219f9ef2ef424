# The paper's two-drone flight (paper_flight_2.yaml: same airframes, lines, crosswind, gusts
# and +-0.1 m/s airspeeds) flown by the product's law instead of the published one: the
# rearmost law with speed adaptation, through the exact amplitude law. The published law keeps
# its dv / slope = 4 m here; this holds a mean gap below 0.5 m over the last 100 s of 300 s for
# seeds 0-9 (0.21-0.48 m; README "Formation holding").
# Its gains differ from wind_mismatch_8's, which needs the gap-rate damping (5 s) to close
# +-1 m/s: with two drones in gusts of 0.8 m/s that damping turns each gust's speed change into
# a gap (worst seed 1.22 m with damping_s 5, 0.48 m without). Slope 0.08-0.10 held best, its
# worst seed at 0.46-0.48 m (0.15: 0.49-0.71 m, 0.20: 0.63-0.86 m; speed_adapt_s 5 and 10 s).
name: paper_flight_2_holding
description: Paper fig_exp's two drones and wind, flown by the rearmost law with speed adaptation.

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
    law: exact                   # the model speed adaptation corrects (guidance/adaptation.py)
    a_max_m: 20.0                # the flight's software limit, as flown
  consensus:
    law: rearmost
    slope_mps_per_m: 0.1
    window_periods: 1.0          # a whole period: in wind x ripples at w
    speed_adapt_s: 10.0          # the speed factor's time constant
    damping_s: 0.0               # no gap-rate term (see above)

sim:
  dt_s: 0.01
  duration_s: 300.0
  seed: 0
  integrator: rk4
  omega_limit_radps: 0.5
  wind: {east_mps: 0.0, north_mps: 3.5, gust_std_mps: 0.8, gust_tau_s: 4.0}  # crosswind, shared gusts
