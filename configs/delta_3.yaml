# problem_fig, left: three drones on parallel lines; shifting the middle path's origin forward
# by 30 m turns "abreast in path parameter" into a delta (V) formation with the middle drone
# leading. Product defaults for the law (see default_8.yaml).
name: delta_3
description: Delta formation of three drones on shifted parallel lines (paper problem_fig).
drones:
  - {id: 1, path: {type: line, origin_m: [0, -30], heading_rad: 0}}
  - {id: 2, path: {type: line, origin_m: [30, 0], heading_rad: 0}}    # origin shifted forward
  - {id: 3, path: {type: line, origin_m: [0, 30], heading_rad: 0}}
graph:
  edges: [[1, 2], [2, 3]]
gains:
  v_mps: 8.0
  w_radps: 0.6
  omega_max_radps: 0.7853981634
  amplitude: {law: exact}
  consensus: {law: rearmost, slope_mps_per_m: 0.1, window_periods: 0.5}
sim:
  duration_s: 120.0
  omega_limit_radps: 0.7853981634
  initial: {along_m: [0, 80], left_m: [-10, 10], heading_rad: [-0.5, 0.5]}
