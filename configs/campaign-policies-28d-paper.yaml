# The 28-day paper-scenario part of configs/campaign-policies.yaml at the seeds a shared 2-core machine
# affords (a 28-day run is 336 re-plans; the covariance-aware policies plan ~1 s a window under load).
# Policies at their defaults (no planner.options overrides). The covariance-aware policy first, so a
# cut-short campaign still pairs it with the baselines that finished.
#   cislunar campaign configs/campaign-policies-28d-paper.yaml
#   cislunar compare runs/campaign-policies-28d-paper --baseline round-robin
name: campaign-policies-28d-paper
base: paper.yaml
seed: 20261216
overrides:
  run.recording: false
  run.figures: false
  run.duration_days: 28.0
sweep:
  policies: [predictive-minmax-position, round-robin, greedy-covariance, myopic, random, predictive-max,
             predictive-maxmin]
  seeds: 2
