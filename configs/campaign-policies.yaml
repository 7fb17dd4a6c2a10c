# Every policy on the paper scenario and on the realistic one (configs/paper-realistic.yaml's
# visibility: Sun/Earth/Moon exclusion, occlusion, eclipse, limiting magnitude 18, slew 1 deg/s), at
# 1 day and 28 days, 20 seeds. Seed index i shares truth and noise draws across policies and grid
# points, so `cislunar compare` pairs them by seed. The operational numbers to read:
# worst_pos_sigma_km_mean (time-averaged worst target position 1-sigma), worst_pos_sigma_km_p95,
# custody_all_days (runs that never get there are counted), custody_all_fraction, planner_wall_s.
#   cislunar campaign configs/campaign-policies.yaml [--workers N]
#   cislunar compare runs/campaign-policies --baseline round-robin
# The whole grid is 10 policies x 4 grid points x 20 seeds = 800 runs; the covariance-aware policies
# plan ~1-4 s a window on a loaded 2-core machine (28 days: 336 windows), so the 28-day points take
# CPU-hours. The subsets the README's study ran (policies at their defaults): campaign-policies-1d.yaml,
# campaign-policies-28d-paper.yaml, campaign-policies-28d-realistic.yaml.
name: campaign-policies
base: paper.yaml
seed: 20261216
overrides:
  run.recording: false
  run.figures: false
  planner.options.max_iterations: 20   # Frank-Wolfe iterations per window (covariance-aware policies)
  planner.options.max_moves: 20        # local-search moves per window
sweep:
  policies: [round-robin, random, myopic, greedy-covariance, predictive-max, predictive-maxmin,
             predictive-logdet, predictive-maxmin-logdet, predictive-position, predictive-minmax-position]
  seeds: 20
  grid:
    visibility:
      paper: {}             # every constraint off: the paper scenario
      realistic:
        sun_exclusion_deg: 40.0
        earth_limb_deg: 10.0
        moon_limb_deg: 5.0
        occlusion: true
        eclipse: true
        max_range_km: null
        limiting_magnitude: 18.0
        target_diameter_m: 2.0
        target_albedo: 0.2
        noise_ref_magnitude: 16.0
        noise_background_ratio: 0.0
        slew_rate_deg_s: 1.0
        settle_s: 10.0
        sun_angle0_deg: 0.0
    run.duration_days: {1d: 1.0, 28d: 28.0}
