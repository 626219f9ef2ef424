# wind_mismatch_8 (the same drones, tree, wind and airspeed offsets: keep the two alike, a test
# checks it) flown by the `meeting` law: each drone learns by min/max propagation the front and
# rear drones, the slowest top speed and the time to meet, and flies to one meeting point so
# that all arrive together, on its own speed curve (the achieved average speed at each model
# speed asked), which the simulator measures first by flying each drone alone through the same
# wind (sim/calibration.py: a few seconds before the first tick). Seeds 0-9: 1.15-1.46x each
# seed's physical bound and 0.17-0.25 m RMS after, the issue's 1.5x and 0.3 m, where the
# rearmost law of wind_mismatch_8.yaml reads up to 2.02x (README "Formation holding"). Over
# MAVLink too (`fgcs station` + `fgcs sim swarm`: the plan travels in FORMATION_STATUS /
# FORMATION_NEIGHBOR.plan). Simulated drones only: a stock autopilot's agent, and `fgcs agent`,
# have no speed curve and refuse this law (exit 2, naming it).
name: wind_mismatch_8_meeting
description: wind_mismatch_8 flown by the meeting law on calibrated speed curves (simulated drones).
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
    law: meeting                 # the bound's plan on each drone's speed curve (the top of this file)
    slope_mps_per_m: 0.06        # the rearmost law's (unused here: 1 / horizon_s once close)
    k_i_mps_per_m_s: 0.0
    max_age_s: 5.0
    window_periods: 1.0          # a whole period: in wind x ripples at w, which half removes not
    speed_adapt_s: 10.0          # the speed factor's time constant, asked through after curve_s
    damping_s: 5.0               # the rearmost law's (unused here)
    horizon_s: 14.0              # the plan's least time to meet; 1 / the slope once close
    curve_s: 60.0                # speeds asked through the curve this long, then through the
                                 # speed factor measured at the amplitude flown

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
