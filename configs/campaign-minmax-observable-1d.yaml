# The realistic scenario of configs/campaign-policies-1d.yaml (the same campaign seed: seed index i has
# the same truth and noise draws there) at 1 day, 20 seeds, with the covariance-aware policies'
# objective restricted to the observable targets of each window (planner.options.targets: observable;
# the other policies do not take the option, so it is dropped for them). Paired against the policies
# it is compared with, and against the unrestricted min-max position objective of
# configs/campaign-policies-1d.yaml (same seeds, the option at its default):
#   cislunar campaign configs/campaign-minmax-observable-1d.yaml
#   cislunar compare runs/campaign-minmax-observable-1d --baseline greedy-covariance
name: campaign-minmax-observable-1d
base: paper.yaml
seed: 20261216
overrides:
  run.recording: false
  run.figures: false
  run.duration_days: 1.0
  planner.options: {backend: direct, targets: observable}
sweep:
  policies: [predictive-minmax-position, greedy-covariance, predictive-max]
  seeds: 20
  grid:
    visibility:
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
