# The issue's example: a Moon mission with the rig's load mass, the support stiffness and
# the noise seed drawn at random (40 runs of 2.2 s simulated: a few minutes on 2 cores).
scenario: mission-moon
controller: pdtrc
set: {landing.T_d: 0.6}            # fixed overrides, the --set names
vary:                              # any --set name
  rig.m_l: {uniform: [35.0, 55.0]}
  support.k_l: {normal: [15000.0, 3000.0]}
  sensors.noise_seed: {integers: [0, 1000]}
samples: 40                        # Monte Carlo draws (or `grid:` for a full grid)
seed: 1
metrics: [landing_force_error_max_after_Td, max_compression, meets_specs_after_Td]
