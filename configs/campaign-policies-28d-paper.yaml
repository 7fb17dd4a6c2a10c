# The 28-day paper-scenario part of configs/campaign-policies.yaml at the seeds a shared 2-core machine
# affords (a 28-day run is 336 re-plans). Policies at their defaults (no planner.options overrides): the
# covariance-aware ones first, so a cut-short campaign still pairs them with the baselines that
# finished; the paper's predictive-max and predictive-maxmin last.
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
  policies: [predictive-minmax-position, predictive-position, round-robin, greedy-covariance, random, myopic,
             predictive-max, predictive-maxmin]
  seeds: 5
