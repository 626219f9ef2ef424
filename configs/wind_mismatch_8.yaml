# What real flights have, on the paper's 8 drones and tree: a 4 m/s crosswind (half the 8 m/s
# airspeed) and airspeeds off by up to +-1 m/s (drone 1 flies 9 m/s, drone 2 7 m/s). At A = 0 the
# drones then average 5.74-8.06 m/s along their lines, and the fastest can slow only to 5.23 at
# the amplitude cap: every gap a model-based law leaves is Delta v / slope (15-20 m here, and
# the rear role hunts between drones). The rearmost law with speed adaptation learns each
# drone's achieved / model speed and closes them all: README "Formation holding" measures it
# (bound, convergence time and residual per seed; `benchmarks/formation_holding.py`).
# wind_mismatch_8_meeting.yaml is this scenario on the meeting law: simulated drones fly the
# bound's own plan on each drone's calibrated speed curve, 1.15-1.46x the bound where rearmost
# needs up to 2x; a stock autopilot's agent has no such curve and refuses it (README,
# Limitations), so this config stays on rearmost. Keep the two alike (a test checks it).
name: wind_mismatch_8
description: default_8 in a 4 m/s crosswind with airspeed offsets of up to +-1 m/s.
home: {lat_deg: 37.1773, lon_deg: -3.5986, alt_m: 720.0}

drones:                          # the paper's lines; each airframe flies a little fast or slow
  - {id: 1, path: {type: line, origin_m: [0, 0.0], heading_rad: 0}, airspeed_offset_mps: +1.00}
  - {id: 2, path: {type: line, origin_m: [0, 22.857], heading_rad: 0}, airspeed_offset_mps: -1.00}
  - {id: 3, path: {type: line, origin_m: [0, 45.714], heading_rad: 0}, airspeed_offset_mps: +0.50}
  - {id: 4, path: {type: line, origin_m: [0, 68.571], heading_rad: 0}, airspeed_offset_mps: -0.50}
  - {id: 5, path: {type: line, origin_m: [0, 91.429], heading_rad: 0}, airspeed_offset_mps: -0.75}
  - {id: 6, path: {type: line, origin_m: [0, 114.286], heading_rad: 0}, airspeed_offset_mps: +0.75}
  - {id: 7, path: {type: line, origin_m: [0, 137.143], heading_rad: 0}, airspeed_offset_mps: -0.25}
  - {id: 8, path: {type: line, origin_m: [0, 160.0], heading_rad: 0}, airspeed_offset_mps: +0.25}

graph:                           # the paper's spanning tree
  edges: [[1, 2], [2, 3], [3, 4], [3, 5], [4, 6], [5, 7], [6, 8]]

gains:
  v_mps: 8.0
  w_radps: 0.6
  k_e_per_s: 0.18
  k_n_radps: 1.0
  omega_max_radps: 0.7853981634  # the airframe's turn-rate (bank) limit, known to the controller
  amplitude:
    law: exact                   # inverse of (2v/pi) E((A w/v)^2), NOTES erratum 4
    a_max_m: 12.933              # 0.97 v/w
    filter_radps: 2.0            # A follows A_d smoothly (never jumps)
  consensus:
    law: rearmost                # meeting: wind_mismatch_8_meeting.yaml (the top of this file)
    slope_mps_per_m: 0.06        # lower than still air's 0.12: the approach is slower in wind
    k_i_mps_per_m_s: 0.0
    max_age_s: 5.0
    window_periods: 1.0          # a whole period: in wind x ripples at w, which half removes not
    speed_adapt_s: 10.0          # each drone learns achieved / model speed (guidance.adaptation)
    damping_s: 5.0               # the gap's rate damps the approach

sim:
  dt_s: 0.01
  duration_s: 400.0
  seed: 0
  integrator: rk4
  omega_limit_radps: 0.7853981634
  wind: {east_mps: 0.0, north_mps: 4.0}   # a 4 m/s crosswind from the south: half of v
  initial:
    along_m: [0.0, 100.0]
    left_m: [0.0, 20.0]
    heading_rad: [-1.5707963268, 1.5707963268]

station:                         # how `fgcs station` runs it (--link / --relay-hz override)
  links: ["udpin:127.0.0.1:14550"]  # append ?loss=0.2&delay_ms=200 to rehearse a poor radio
  forwards: []                   # e.g. udpout:127.0.0.1:14551 for QGroundControl (watch-only)
  relay_hz: 5.0                  # per edge, in the drones' clock
  lost_after_s: 3.0
  sysid: 255
