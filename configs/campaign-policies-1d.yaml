# The 1-day part of configs/campaign-policies.yaml at 20 seeds, sized for a shared 2-core machine: the
# paper scenario and the realistic one (configs/paper-realistic.yaml's visibility), every baseline, the
# paper's predictive policies and the cheapest certified covariance-aware policy at its defaults (no
# planner.options overrides, so every run's config, hence its fingerprint, stays that of the policy's
# defaults). Seed index i shares truth and noise draws across policies and grid points.
#   cislunar campaign configs/campaign-policies-1d.yaml
#   cislunar compare runs/campaign-policies-1d --baseline round-robin
name: campaign-policies-1d
base: paper.yaml
seed: 20261216
overrides:
  run.recording: false
  run.figures: false
  run.duration_days: 1.0
sweep:
  policies: [round-robin, random, myopic, greedy-covariance, predictive-minmax-position, predictive-position,
             predictive-max, predictive-maxmin]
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
