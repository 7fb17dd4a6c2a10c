# configs/campaign-policies-28d-realistic.yaml (the same campaign seed: seed index i has the same truth
# and noise draws there) with the covariance-aware policies' objective restricted to the observable
# targets of each window (planner.options.targets: observable; the other policies do not take the
# option, so it is dropped for them: greedy-covariance here repeats that campaign's runs, the baseline
# to pair against in this folder):
#   cislunar campaign configs/campaign-minmax-observable-28d-realistic.yaml
#   cislunar compare runs/campaign-minmax-observable-28d-realistic --baseline greedy-covariance
name: campaign-minmax-observable-28d-realistic
base: paper-realistic.yaml
seed: 20261216
overrides:
  run.recording: false
  run.figures: false
  run.duration_days: 28.0
  planner.options: {backend: direct, targets: observable}
sweep:
  policies: [predictive-minmax-position, greedy-covariance]
  seeds: 6
