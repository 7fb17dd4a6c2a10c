# configs/campaign-policies-28d-realistic.yaml (the same campaign seed: seed index i has the same truth
# and noise draws there) with the covariance-aware policies' block starts on
# (planner.options.block_lengths: one observer on one target for the window's first 2, 5, 10 or 20
# steps, tried before the local search; see policies.frank_wolfe.block_starts). Paired against the
# runs of that campaign by seed index.
#   cislunar campaign configs/campaign-blocks-28d-realistic.yaml
name: campaign-blocks-28d-realistic
base: paper-realistic.yaml
seed: 20261216
overrides:
  run.recording: false
  run.figures: false
  run.duration_days: 28.0
  planner.options: {backend: direct, block_lengths: [2, 5, 10, 20]}
sweep:
  policies: [predictive-position, predictive-minmax-position]
  seeds: 5
