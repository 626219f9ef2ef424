# The gain study of README "Sweeps": slope x window x integral gain, with speed adaptation on
# and off, over ten seeds of wind_mismatch_8 (a 4 m/s crosswind at v = 8 m/s, airspeeds off by
# up to +-1 m/s). Which gains hold the formation when the model is wrong?
#   fgcs sweep configs/sweeps/slope_window_ki.yaml --dry-run     # 640 runs, the estimate
#   fgcs sweep configs/sweeps/slope_window_ki.yaml               # -> sweeps/slope_window_ki
#   fgcs sweep report sweeps/slope_window_ki                     # report.html
name: slope_window_ki
description: slope x window x integral gain (x speed adaptation) in wind and airspeed mismatch
base: ../wind_mismatch_8.yaml    # relative to this file
duration_s: 400                  # each run; 1 m for good within it counts as converged
seeds: 10                        # seeds 0..9: the initial poses drawn by sim.initial
grid:                            # every combination: 4 x 2 x 4 x 2 = 64 settings
  gains.consensus.slope_mps_per_m: [0.04, 0.06, 0.08, 0.10]
  gains.consensus.window_periods: [0.5, 1.0]     # in periods of w: half removes the 2w ripple
  gains.consensus.k_i_mps_per_m_s: [0.0, 0.0005, 0.002, 0.01]
  gains.consensus.speed_adapt_s: [0.0, 10.0]     # 0: off (the integral alone must do it)
