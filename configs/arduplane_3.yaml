# Three stock ArduPlanes (no formation code on board) flown by the formation agent in GUIDED
# (issue 6): parallel lines 100 m apart heading east, 150 m out of step (75 m per edge), at
# ~20 m/s with a 3 m/s crosswind from the south. The simulated ArduPlane (sim.arduplane) turns
# at 0.7 of g tan(bank)/V, as a real one was measured to, so the agent must close its loop on
# measured course. `fgcs sim swarm` flies the planes; each sends to its agent's udpin
# (autopilot.url), and `fgcs station` / `fgcs serve` host the agents in-process.
name: arduplane_3
description: three stock ArduPlanes in GUIDED, 150 m out of step, 3 m/s crosswind
drones:
  - id: 1
    path: {type: line, origin_m: [0.0, 0.0], heading_rad: 0.0}
    initial: {x_m: 75.0, y_m: 0.0, heading_rad: 0.0}
    autopilot: {kind: arduplane, url: "udpin:127.0.0.1:14601"}
  - id: 2
    path: {type: line, origin_m: [0.0, 100.0], heading_rad: 0.0}
    initial: {x_m: 0.0, y_m: 100.0, heading_rad: 0.0}
    autopilot: {kind: arduplane, url: "udpin:127.0.0.1:14602"}
  - id: 3
    path: {type: line, origin_m: [0.0, 200.0], heading_rad: 0.0}
    initial: {x_m: -75.0, y_m: 200.0, heading_rad: 0.0}
    autopilot: {kind: arduplane, url: "udpin:127.0.0.1:14603"}
graph:
  edges: [[1, 2], [2, 3]]
gains:
  v_mps: 20.0
  w_radps: 0.6            # the oscillation: 0.6 rad/s, up to 18 m
  k_e_per_s: 0.12
  k_n_radps: 0.6
  omega_max_radps: 0.35   # what 45 deg of bank turns at 0.7 efficiency and 20 m/s
  amplitude: {law: exact, a_max_m: 18.0}
  consensus:
    law: rearmost           # the drones ahead wait for the rearmost's estimate (README)
    slope_mps_per_m: 0.06   # 0.07 converged as fast but swung +-1 m for good (slope x the
                            # window's 5 s lag at the edge of stable); 0.05 took 123 s
    window_periods: 1.0     # a whole period: in a crosswind x ripples at w
    speed_adapt_s: 20.0     # each plane learns its achieved / model speed: an airspeed bias
                            # (a few tenths of m/s on real planes) leaves no gap (12 m before)
sim:
  dt_s: 0.02
  duration_s: 240.0
  wind: {east_mps: 0.0, north_mps: 3.0}
  arduplane: {turn_efficiency: 0.7, roll_tau_s: 0.4, roll_limit_deg: 45.0, alt_m: 100.0}
station:
  links: ["udpin:127.0.0.1:14550"]
stock:
  mapping: attitude
  position_hz: 20.0
  max_bank_deg: 45.0
  alt_floor_m: 40.0
  alt_ceiling_m: 300.0
  fence_margin_m: 120.0   # a drone farther than this from its own line disengages
  fence_radius_m: 8000.0
