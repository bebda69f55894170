# A small example study: the lunar descent (0.3 s simulated) with PdTRC, the load mass
# and the observer's convergence time drawn at random. 12 runs: under a minute.
#   sgo-drake study studies/example-descent.yaml --out out/example-descent
scenario: descent-moon
controller: pdtrc
description: load mass and descent gain spread, Moon descent
set: {t_final: 0.3, scenario.disturbance.kind: d2}
vary:
  rig.m_l: {uniform: [35.0, 55.0]}
  descent.k: {normal: [10.0, 2.0], bounds: [5.0, 15.0]}
  sensors.noise_seed: {integers: [0, 1000]}
samples: 12
seed: 7
metrics: [force_error_max, force_error_max_after_Tp, velocity_error_max_after_Tp,
          observer_error_max_after_To]
time_limit_s: 60
