# The paper's open-loop comparison (table "Comparison of the tasking algorithm performance"):
# `cislunar paper-table`. One planning window of the catalog scenario (paper tables "Observer/Target
# Libration Point Orbits"), prior information zero, metrics of the Fisher information projected to
# t_f = t_L in nondimensional units.
#
# The paper does not state its sigma, exposure, buffer or horizon; these defaults are our choice:
# a 1 arcsec sensor, 600 s exposures (the paper: "of the order 1e2 ~ 1e3 seconds"), one look every
# 4000 s (600 s exposure + 3400 s buffer for steering and settling), 100 steps (the paper-scale
# 3 x 7 x 100 problem), so t_L = t0 + 4.0e5 s = t0 + 1.044 TU (4.63 days), at least one TU as the
# dynamics need time to deform the information. Derived: t_L_tu = t0_tu + steps (exposure_s + buffer_s) / TU_S.
sigma_arcsec: 1.0      # angle-noise 1-sigma, arcsec (direction cosine; the rate noise scales as sqrt(2)/dt)
exposure_s: 600.0      # exposure dt, s
buffer_s: 3400.0       # steering buffer eps, s; decision step dt + eps = 4000 s
steps: 100             # decision steps L
t0_tu: 0.0             # window start, TU (catalog phases are at t = 0)
n_min: 2               # minimum looks per target (the paper: 2)
observers: [1, 2, 3]   # catalog observer ids
targets: [1, 2, 3, 4, 5, 6, 7]  # catalog target ids
mip_rel_gap: 1.0e-3    # certified relative gap at which predictive-maxmin stops (predictive-max is exact);
                       # 1e-4 is not reached in 60 s here (a real integrality gap, see STACK-NOTES)
# rounds / node_limit: the work budgets (null: the policies' defaults) decide the result, the same under any load
# time_limit_s: 60.0   # optional wall-clock safety net per predictive policy, s
