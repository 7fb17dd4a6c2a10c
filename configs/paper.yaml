# The paper's scenario closed loop: 3 observers and 7 targets of the catalog (paper tables
# "Observer/Target Libration Point Orbits"), re-planned every executed block from the filters' estimates.
scenario:
  observers: [1, 2, 3]
  targets: [1, 2, 3, 4, 5, 6, 7]
  start_tu: 0.0
sensor:
  sigma_arcsec: 2.0        # angle noise 1-sigma
  exposure_s: 300.0        # dt
  buffer_s: 60.0           # steering buffer eps; decision step dt + eps = 6 min
  n_min: 2                 # looks per target in every executed block
  noise: true
estimator:
  kind: ekf
  initial:
    pos_sigma_km: 10.0
    vel_sigma_mps: 10.0
  process_noise:
    accel_psd_m2_s3: auto  # the filters' white-acceleration PSD, tuned per truth model (README): 1e-12 cr3bp, 1.5e-5 bcr4bp m^2/s^3
truth:
  dynamics: cr3bp          # cr3bp (the filters' own model, the paper's) | bcr4bp (Sun-perturbed truth and observers)
planner:
  policy: predictive-maxmin
  options:
    backend: direct        # sparse matrices straight to HiGHS (the Pyomo model is the readable twin)
  window_steps: 60         # 6 h planning window
  execute_steps: 20        # re-plan every 2 h
  evaluation: window_end
  # time_limit_s: 60     # optional wall-clock safety net per window, s; results come from the work budgets
  #                      # (planner.rounds, planner.node_limit), the same on any machine and under any load
  mip_rel_gap: 1.0e-2
run:
  seed: 0
  duration_days: 28.0       # ~6.3 TU: every target orbit completes at least one period
  output_dir: runs
  custody_threshold_km: 100.0
