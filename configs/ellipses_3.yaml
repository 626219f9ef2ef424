# problem_fig, right: three identical ellipses whose centres are aligned 30 m apart. Equal arc
# length on translated copies of one path puts the drones at translated positions: once
# synchronised they fly parallel, 30 m apart, while orbiting. The path parameter is the
# unwrapped arc length, so x_bar keeps growing lap after lap.
name: ellipses_3
description: Three drones on aligned ellipses flying parallel while orbiting (paper problem_fig).
drones:
  - {id: 1, path: {type: ellipse, center_m: [0, -30], semi_x_m: 120, semi_y_m: 80}}
  - {id: 2, path: {type: ellipse, center_m: [0, 0], semi_x_m: 120, semi_y_m: 80}}
  - {id: 3, path: {type: ellipse, center_m: [0, 30], semi_x_m: 120, semi_y_m: 80}}
graph:
  edges: [[1, 2], [2, 3]]
gains:
  v_mps: 8.0
  w_radps: 0.6
  omega_max_radps: 0.7853981634
  amplitude: {law: exact}
  # One full period here, not the half period of default_8: on a curve a lateral offset d
  # changes the arc-length rate by (1 - curvature d), so the oscillation puts a ripple at w
  # (not only 2w) into x, which only a whole-period window removes (half a period left the
  # gaps hunting at +-0.8 m; measured).
  consensus: {law: rearmost, slope_mps_per_m: 0.07, window_periods: 1.0}
sim:
  duration_s: 150.0
  omega_limit_radps: 0.7853981634
  initial: {along_m: [0, 120], left_m: [-10, 10], heading_rad: [-0.5, 0.5]}
