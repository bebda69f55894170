# Beside landing-law.yaml: the same search for the force-tracking PAM law (the PAM
# pressure that makes the force map give F_p = F_s, no sliding surface: law (29)'s
# gamma and eta_L do not apply; T_d only sets when the objectives are measured).
# Ranges as in landing-law.yaml.
#   sgo-drake study studies/landing-law-force-tracking.yaml --out out/landing-law-ft --workers 2
scenario: landing-moon
controller: pdtrc
description: the force-tracking PAM law (inverts the force map for F_p = F_s) beside law (29)
set: {pam_law: force_tracking}
optimize:
  objective: landing_force_error_max
  direction: minimize
  bounds:
    landing.T_d: [0.2, 1.5]
    landing.k_p: [100.0, 20000.0]
    landing.k_v: [10.0, 400.0]
    support.k_l: [5000.0, 60000.0]
    support.c_l: [200.0, 6000.0]
  budget: 240
  method: differential_evolution
pareto: [landing_force_error_max, settling_time_force]
seed: 7
metrics: [landing_force_error_max, settling_time_force, landing_force_error_max_after_Td,
          max_compression, meets_specs_after_Td]
time_limit_s: 60
