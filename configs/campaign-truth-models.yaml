# The truth-model benchmark as a campaign: the paper scenario (configs/paper.yaml, 28 days) under each
# truth model x filter with the tuned process noise (accel_psd_m2_s3: auto), predictive-max (the
# cheapest predictive policy). Seed index i shares truth and noise draws across the four cells.
#   nice -n 5 cislunar campaign configs/campaign-truth-models.yaml --workers 2
#   cislunar compare runs/campaign-truth-models --baseline predictive-max
name: campaign-truth-models
base: paper.yaml
seed: 20240615
overrides:
  run.recording: false
  run.figures: false
sweep:
  policies: [predictive-max]
  seeds: 30
  grid:
    truth.dynamics: [cr3bp, bcr4bp]
    estimator.kind: [ekf, ukf]
