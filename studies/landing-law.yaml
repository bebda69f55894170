# The open question of our reproduction: can law (29) meet the paper's landing claim (peak
# |F_p - F_s| <= 30 N after touchdown, Figs. 8-9) with some setting of the parameters the
# paper leaves to us? Lunar landing from touchdown at 1.807 m/s (landing-moon, PdTRC:
# impedance motor law eqs. 24-26 and PdT PAM law (29)); differential evolution over the
# assumed landing parameters, within these ranges:
# - landing.gamma (sliding-surface slope) 1-100 1/s, eta_L (PdT exponent) 0.1-0.9 and
#   T_d (predefined time) 0.2-1.5 s: around R-15's 10 1/s, 0.4, 0.6 s;
# - landing.k_p 100-20000 1/s^2 and k_v 10-400 1/s: impedance natural frequencies of
#   about 10 to 140 rad/s, damping ratios from light to heavy (R-16's 2500, 110);
# - support.k_l 5000-60000 N/m and c_l 200-6000 N s/m: a soft foam pad to a stiff spring
#   pad for a 45 kg load (static sag 1.2 to 15 mm at the Moon), around 15000, 1650.
#   sgo-drake study studies/landing-law.yaml --out out/landing-law --workers 2
scenario: landing-moon
controller: pdtrc
description: law (29) settings for the paper's 30 N landing claim, and the settling time
set: {pam_law: pdt}
optimize:
  objective: landing_force_error_max
  direction: minimize
  bounds:
    landing.gamma: [1.0, 100.0]
    landing.eta_L: [0.1, 0.9]
    landing.T_d: [0.2, 1.5]
    landing.k_p: [100.0, 20000.0]
    landing.k_v: [10.0, 400.0]
    support.k_l: [5000.0, 60000.0]
    support.c_l: [200.0, 6000.0]
  budget: 480
  method: differential_evolution
pareto: [landing_force_error_max, settling_time_force]
seed: 7
metrics: [landing_force_error_max, settling_time_force, landing_force_error_max_after_Td,
          max_compression, meets_specs_after_Td]
time_limit_s: 60
