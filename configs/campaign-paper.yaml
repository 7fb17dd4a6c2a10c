# The paper's comparison as a Monte Carlo campaign: its three policies on the paper scenario
# (configs/paper.yaml: 3 observers, 7 targets), 20 seeds each. Seed index i shares truth and noise
# draws across the policies, so `cislunar compare runs/campaign-paper` pairs them by seed.
#   cislunar campaign configs/campaign-paper.yaml [--workers N] [--executor dask]
#   cislunar compare runs/campaign-paper --baseline myopic
name: campaign-paper
base: paper.yaml          # relative to this file
seed: 20240601            # campaign seed; run seeds are its SeedSequence children
overrides:                # applied to every run (dotted paths of the run config)
  run.recording: false    # no per-run rerun recording ...
  run.figures: false      # ... nor per-run figures: `cislunar compare` draws the campaign's
sweep:
  policies: [myopic, predictive-max, predictive-maxmin]
  seeds: 20
