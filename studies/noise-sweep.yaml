# Sampling and speed-sensor noise (README "Results against the paper"): the lunar descent
# with PdTRC under the d2 disturbance, force error after T_p against the controller sample
# period and the speed-noise std. acceleration_source: plant (omega_dot from the plant, the
# sampling rows) or filtered (1 ms filtered derivative of the noisy speed, the noise rows).
# 2 x 4 x 5 = 40 runs, a few minutes on 2 workers.
#   sgo-drake study studies/noise-sweep.yaml --out out/noise-sweep --workers 2
scenario: descent-moon
controller: pdtrc
description: force error after T_p against sample period and speed-sensor noise, Moon, d2
set: {scenario.disturbance.kind: d2, sensors.derivative_time_constant: 1.0e-3}
grid:
  sensors.acceleration_source: [plant, filtered]
  sensors.omega_noise_std: [0.0, 1.0e-4, 1.0e-3, 1.0e-2]
  sensors.sample_period: [0.0, 1.0e-4, 2.0e-4, 5.0e-4, 1.0e-3]
seed: 1
metrics: [force_error_max_after_Tp, velocity_error_max_after_Tp, force_error_max]
time_limit_s: 300
