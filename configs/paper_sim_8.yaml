# The paper's 8-drone simulation (fig_sim) exactly as the authors ran it: NOTES.md, table
# "Values the authors used". Their k_u = 0.16 in the caption is not what ran: the flown
# slope d x_bar_dot_d / d e is 0.07. Expect neighbour gaps below 1 m only after 200-300 s
# (120 s, the figure's length, is not converged: edge error ~7 m).
name: paper_sim_8
description: Paper fig_sim, 8 drones on parallel lines, spanning tree, published law.
home: {lat_deg: 37.1773, lon_deg: -3.5986, alt_m: 720.0}  # Granada (flight field)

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
  v_mps: 8.0                     # constant airspeed
  w_radps: 0.6                   # oscillation frequency
  k_e_per_s: 0.18
  k_n_radps: 1.0
  amplitude:
    law: k_a                     # paper A_i
    k_a: 1.35
    a_max_m: 12.933              # 0.97 v/w
  consensus:
    law: paper                   # semi_line, flown sign (NOTES erratum 3)
    slope_mps_per_m: 0.07
    window_periods: 1.0          # x_bar over one period T = 2 pi / w

sim:
  dt_s: 0.01
  duration_s: 120.0
  seed: 0
  integrator: euler              # the authors' integrator
  omega_limit_radps: 0.7853981634  # +-pi/4 in their plant (the paper says none)
  initial:                       # p_x ~ U(0,100), p_y = y_i + U(0,20), theta ~ U(-pi/2, pi/2)
    along_m: [0.0, 100.0]
    left_m: [0.0, 20.0]
    heading_rad: [-1.5707963268, 1.5707963268]
