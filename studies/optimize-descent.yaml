# Optimiser mode: tune the PdTRC switching gain and boundary layer of the lunar descent
# (d2, 0.3 s simulated) for the smallest force error after T_p; 40 runs.
#   sgo-drake study studies/optimize-descent.yaml --out out/optimize-descent --workers 2
scenario: descent-moon
controller: pdtrc
description: PdTRC gain k and boundary layer eta_bl for the force error after T_p, Moon, d2
set: {t_final: 0.3, scenario.disturbance.kind: d2}
optimize:
  objective: force_error_max_after_Tp
  direction: minimize
  bounds: {descent.k: [2.0, 40.0], descent.eta_bl: [0.02, 1.0]}
  budget: 40
  method: differential_evolution
seed: 1
metrics: [force_error_max_after_Tp, force_error_max, velocity_error_max_after_Tp]
time_limit_s: 60
