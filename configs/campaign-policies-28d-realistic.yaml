# The 28-day realistic part of configs/campaign-policies.yaml (configs/paper-realistic.yaml) at the seeds
# a shared 2-core machine affords. With slew conflicts the paper's predictive-max plans for ~75-140 s
# a run (its windows end in the MIP more often) and predictive-maxmin for ~20-25 s.
# Policies run in list order (each at every seed before the next), the cheapest-to-skip last.
#   cislunar campaign configs/campaign-policies-28d-realistic.yaml
#   cislunar compare runs/campaign-policies-28d-realistic --baseline greedy-covariance
name: campaign-policies-28d-realistic
base: paper-realistic.yaml
seed: 20261216
overrides:
  run.recording: false
  run.figures: false
  run.duration_days: 28.0
sweep:
  policies: [predictive-position, greedy-covariance, round-robin, random, myopic, predictive-maxmin,
             predictive-max, predictive-minmax-position]
  seeds: 7
