# The product's recommended settings for the paper's 8 drones (same paths, graph, speed,
# plant and initial-pose recipe as paper_sim_8.yaml). What changes, and why (measured with
# seeds 0-9, see README "Consensus laws"):
#  - consensus law `rearmost`: each drone tracks a distributed estimate of the rearmost drone's
#    x_bar and closes its own gap, instead of waiting on the tree's slowest mode;
#  - x_bar over half a period: on straight paths the path speed ripples at 2w, which half a
#    period removes exactly, with half the lag (use a whole period on curved paths);
#  - the exact elliptic amplitude law (no fitted k_a);
#  - slope 0.12 (1/s): fastest of 0.08 / 0.10 / 0.12 / 0.15 in the sweep.
# Result: all neighbour gaps below 1 m within 31-45 s for seeds 0-9 (paper law: 139-395 s,
# three seeds not within 450 s).
name: default_8
description: Recommended settings, 8 drones on the paper's lines and tree.
home: {lat_deg: 37.1773, lon_deg: -3.5986, alt_m: 720.0}

drones:                          # horizontal lines y_i = 0 .. 160 m, 8 evenly spaced, from x = 0
  - {id: 1, path: {type: line, origin_m: [0, 0.0], heading_rad: 0}}
  - {id: 2, path: {type: line, origin_m: [0, 22.857], heading_rad: 0}}
  - {id: 3, path: {type: line, origin_m: [0, 45.714], heading_rad: 0}}
  - {id: 4, path: {type: line, origin_m: [0, 68.571], heading_rad: 0}}
  - {id: 5, path: {type: line, origin_m: [0, 91.429], heading_rad: 0}}
  - {id: 6, path: {type: line, origin_m: [0, 114.286], heading_rad: 0}}
  - {id: 7, path: {type: line, origin_m: [0, 137.143], heading_rad: 0}}
  - {id: 8, path: {type: line, origin_m: [0, 160.0], heading_rad: 0}}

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
    law: rearmost
    slope_mps_per_m: 0.12
    k_i_mps_per_m_s: 0.0
    max_age_s: 5.0
    window_periods: 0.5          # in wind use 1.0 (x ripples at w): configs/wind_mismatch_8.yaml
    speed_adapt_s: 0.0           # speed adaptation (guidance.adaptation) is off here: it holds in
                                 # the batch simulator but not yet through the real relay (README)

sim:
  dt_s: 0.01
  duration_s: 120.0
  seed: 0
  integrator: rk4
  omega_limit_radps: 0.7853981634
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
