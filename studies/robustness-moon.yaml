# Robustness of the landing on the Moon: 1000 drawn rigs, each flown by PdTRC, FF-PID and
# OF-MPC (the same 1000 rigs for the three: 3000 missions of 2.2 s simulated). The
# controllers keep the nominal model (controller_model: nominal) while the rig varies:
# the question is how often the landing objectives still hold when the rig is not the
# one the controllers were designed for.
#   sgo-drake study studies/robustness-moon.yaml --out out/robustness-moon --workers 2
#
# Ranges, around the defaults (docs/model.md section 10), and why:
# - rig.m_l 45 kg +-20 %: payload mass known to a class of lander, not to the kilogram;
# - rig.c_r 0.05 N m s/rad +-50 %: drum friction is assumed, never measured here;
# - the PAM fit (eq. 10) at the operating point: its terms cancel there (k11 x_p0 = -38.8 kN,
#   k21 x_p0^2 = 19.9 kN, f1 = 18.6 kN against F_s = 367.5 N), so a few percent on one
#   stiffness coefficient is another muscle, not an uncertain fit (a first draw with
#   k11, k12 +-3 % made half the rigs unable to hold the load in [0, 6] bar). Varied
#   instead: the static force pam.f1 +-55 N (+-15 % of F_s) and the pressure gain
#   through pam.f2 +-19.5 N/bar (+-10 % of the effective 195 N/bar at the operating
#   point), and the damping pam.b11, b12 +-30 % (assumed);
# - support.k_l 15000 N/m, c_l 1650 N s/m +-30 %: the support is assumed;
# - the drum torque disturbance d2 at 0 to 1.5 times its amplitude;
# - ideal sensors: sensor noise is the subject of noise-sweep.yaml, and here it would
#   triple the cost (a PdTRC mission with 0.5 N load-cell noise takes 1.7 s against 0.5 s
#   on 2 cores: 3000 missions would take 40 min instead of about 15).
scenario: mission-moon
controller_model: nominal
description: Moon missions on rigs drawn around the defaults, controllers on the nominal model
set:
  scenario.disturbance.kind: d2
vary:
  rig.m_l: {uniform: [36.0, 54.0]}
  rig.c_r: {uniform: [0.025, 0.075]}
  pam.f1: {uniform: [18499.35, 18609.35]}
  pam.f2: {uniform: [-966.686, -927.686]}
  pam.b11: {uniform: [140.0, 260.0]}
  pam.b12: {uniform: [77.0, 143.0]}
  support.k_l: {uniform: [10500.0, 19500.0]}
  support.c_l: {uniform: [1155.0, 2145.0]}
  scenario.disturbance.scale: {uniform: [0.0, 1.5]}
samples: 1000
grid: {controller: [pdtrc, ffpid, ofmpc]}
seed: 2026
metrics: [landing_force_error_max, landing_force_error_max_after_Td,
          landing_velocity_max_after_Td, max_compression, meets_specs_after_Td,
          peak_support_force, touchdown_speed]
time_limit_s: 60
