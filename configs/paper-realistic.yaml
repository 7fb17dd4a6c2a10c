# The paper's scenario closed loop (configs/paper.yaml) with observation realism on (issue 8):
# the planner sees the feasibility mask and slew conflicts along the estimates; the simulator executes
# only the looks the truth allows. Values and why (measured on this scenario's 28-day truth, 3 x 7 pairs):
# - geometry alone (Sun 40 deg, Earth limb 10, Moon limb 5, occlusion, eclipse) refuses ~12% of looks,
#   mostly Sun exclusion (8.3%) and the Moon's limb (3.5%);
# - a 2 m, albedo 0.2 target is magnitude ~15-20 from these observers (median 16.2-19.1 per target);
#   a limiting magnitude of 18 (a small aperture, 300 s exposure) leaves ~67% of looks allowed and every
#   target visible to some observer 58-99% of the time: it constrains (the far observer 3 and the faint
#   target 1 most) without making the scenario infeasible (17 leaves 46%, target 1 visible 51%; 16: 22%);
# - slewing 1 deg/s with 10 s settling in the 60 s buffer: a retarget of more than 50 deg between
#   consecutive steps conflicts (61% of retarget pairs here; 0.5 deg/s would forbid 88%);
# - noise: 2 arcsec at magnitude <= 16, growing photon-limited (median x1.2, at most x2.5 at 18).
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
visibility:
  sun_exclusion_deg: 40.0   # optical baffles: typical 30-45 deg solar exclusion
  earth_limb_deg: 10.0      # bright Earth limb (incl. atmosphere glow)
  moon_limb_deg: 5.0        # Moon limb: smaller, dimmer
  occlusion: true           # no line of sight through Earth or Moon
  eclipse: true             # the target must be sunlit
  max_range_km: null        # no range limit beyond brightness
  limiting_magnitude: 18.0
  target_diameter_m: 2.0
  target_albedo: 0.2
  noise_ref_magnitude: 16.0
  noise_background_ratio: 0.0
  slew_rate_deg_s: 1.0
  settle_s: 10.0
  sun_angle0_deg: 0.0       # Sun on +x at t = 0 (new Moon)
