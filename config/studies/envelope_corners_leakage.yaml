# The leakage estimate theta_5 over every vertex of the envelope (docs/CONTROLLER.md, item 9 of
# the interpretations): the gains of docs/tuning_robust_r10.json (the default before theta_5 was
# adapted) with Gamma_55 = 1e-24 (label aappc_r10_g5), and the same with theta_5 starting at the nominal
# C_t = 7e-12 m^5/(N s) instead of 1e-13 (aappc_r10_ct). The points are those of envelope_corners.yaml.
#   scripts/study.sh --spec config/studies/envelope_corners_leakage.yaml --out out/envelope_corners_leakage
name: envelope_corners_leakage
preset: default
duration: 40.0
steady_window: 10.0
seed: 20261215
draws: 1
corners: all
nominal: true
controllers:
  aappc_r10_g5: {controller_type: aappc, set: {k1: 344.0, k2: 223.0, k3: 934.0, phi1_initial: 0.000688, phi2_initial: 0.215, phi3_initial: 287.0, adaptation_rate_1: 26900000.0, adaptation_rate_2: 2220.0, adaptation_rate_3: 234000.0, adaptation_rate_4: 2110.0, adaptation_rate_6: 100000.0, robust_gain_2: 0.0586, robust_gain_3: 45.3, filter_gain_1: 1530.0, filter_gain_2: 5130.0, phi1_final: 0.000344, phi2_final: 0.09817351598173515, phi3_final: 127.55555555555556, adaptation_rate_5: 1.0e-24}}
  aappc_r10_ct: {controller_type: aappc, set: {k1: 344.0, k2: 223.0, k3: 934.0, phi1_initial: 0.000688, phi2_initial: 0.215, phi3_initial: 287.0, adaptation_rate_1: 26900000.0, adaptation_rate_2: 2220.0, adaptation_rate_3: 234000.0, adaptation_rate_4: 2110.0, adaptation_rate_6: 100000.0, robust_gain_2: 0.0586, robust_gain_3: 45.3, filter_gain_1: 1530.0, filter_gain_2: 5130.0, phi1_final: 0.000344, phi2_final: 0.09817351598173515, phi3_final: 127.55555555555556, adaptation_rate_5: 1.0e-24, theta_hat_initial_5: 7.0e-12}}
scenarios:
  step:
    set: {scenario: step, step.low: 0.0, step.high: 0.02}
    uncertain:
      step_ramp: {params: reference_gen/step.ramp_time, value: {uniform: [0.5, 2.0]}}
      step_period: {params: reference_gen/step.period, value: {uniform: [4.0, 10.0]}}
  sine:
    set: {scenario: sine, sine.offset: 0.0}
    uncertain:
      sine_amplitude: {params: reference_gen/sine.amplitude, value: {uniform: [0.001, 0.015]}}
      sine_frequency: {params: reference_gen/sine.frequency, value: {uniform: [0.25, 1.0]}}
  multisine:
    set: {scenario: multisine}
uncertain:
  load_force: {params: hydraulic_plant/load_force.offset, value: {uniform: [0.0, 1500.0]}}
  load_force_amplitude: {params: hydraulic_plant/load_force.amplitude, value: {uniform: [0.0, 200.0]}}
  load_mass: {params: hydraulic_plant/load_mass, value: {uniform: [24.0, 45.0]}}
  bulk_modulus: {params: hydraulic_plant/bulk_modulus, value: {uniform: [5.6e8, 8.4e8]}}
  flow_gain: {params: hydraulic_plant/flow_gain, factor: {uniform: [0.9, 1.1]}}
  supply_pressure: {params: hydraulic_plant/supply_pressure, value: {uniform: [9.0e6, 11.0e6]}}
  internal_leakage:
    params: [hydraulic_plant/internal_leakage.offset, hydraulic_plant/internal_leakage.amplitude]
    factor: {uniform: [0.0, 3.0]}
  viscous_friction:
    params: [hydraulic_plant/viscous_friction.offset, hydraulic_plant/viscous_friction.amplitude]
    factor: {uniform: [0.5, 2.0]}
  coulomb_friction:
    params: [hydraulic_plant/coulomb_friction.offset, hydraulic_plant/coulomb_friction.amplitude]
    factor: {uniform: [0.5, 2.0]}
  stribeck_friction:
    params: [hydraulic_plant/stribeck_friction.offset, hydraulic_plant/stribeck_friction.amplitude]
    factor: {uniform: [0.5, 2.0]}
figures:
  success_grid: [load_force, load_mass]
  bins: 6
