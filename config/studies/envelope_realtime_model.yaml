# Why AAPPC faults at the stiffest corner of the envelope under the realtime timing
# (docs/ROBUSTNESS_REALTIME.md): every step vertex of the face 24 kg, 840 MPa, flow gain x1.1,
# 11 MPa, no leakage (load, load sine, friction and the step's height, ramp and period at their
# corners), with the plant applying command k from k + 1 on and the law compensating it; the
# law's nominal model (aappc), its bulk modulus set to the plant's (aappc_beta), its flow gain
# set to the plant's (aappc_kq); the defaults r11 and r10 (aappc_r11, aappc_r10).
# docs/CONTROLLER.md, "Every vertex of the envelope", quotes
#   scripts/study.sh --spec config/studies/envelope_realtime_model.yaml --out out/envelope_realtime_model
name: envelope_realtime_model
preset: default
duration: 40.0
steady_window: 10.0
seed: 20261222
draws: 1
corners: all
nominal: false
controllers:
  aappc: {controller_type: aappc, set: {delay_compensation: 1}}
  aappc_beta: {controller_type: aappc, set: {delay_compensation: 1, bulk_modulus: 8.4e8}}
  aappc_kq: {controller_type: aappc, set: {delay_compensation: 1, flow_gain: 8.7307e-8}}
  # the two defaults before (docs/tuning_robust_r11.json, docs/tuning_robust_r10.json)
  aappc_r11: {controller_type: aappc, set: {delay_compensation: 1, k1: 302.0, k2: 342.0, k3: 1670.0, phi1_initial: 0.000787, phi2_initial: 0.178, phi3_initial: 269.0, adaptation_rate_1: 31000000.0, adaptation_rate_2: 2910.0, adaptation_rate_3: 112000.0, adaptation_rate_4: 3090.0, adaptation_rate_6: 225000.0, robust_gain_2: 0.0375, robust_gain_3: 51.4, filter_gain_1: 2860.0, filter_gain_2: 6410.0, phi1_final: 0.0003935, phi2_final: 0.07265306122448979, phi3_final: 129.95169082125605, adaptation_rate_5: 9.56e-25}}
  aappc_r10: {controller_type: aappc, set: {delay_compensation: 1, k1: 344.0, k2: 223.0, k3: 934.0, phi1_initial: 0.000688, phi2_initial: 0.215, phi3_initial: 287.0, adaptation_rate_1: 26900000.0, adaptation_rate_2: 2220.0, adaptation_rate_3: 234000.0, adaptation_rate_4: 2110.0, adaptation_rate_6: 100000.0, robust_gain_2: 0.0586, robust_gain_3: 45.3, filter_gain_1: 1530.0, filter_gain_2: 5130.0, phi1_final: 0.000344, phi2_final: 0.09817351598173515, phi3_final: 127.55555555555556, adaptation_rate_5: 0.0}}
scenarios:
  step:
    set: {scenario: step, step.low: 0.0}
    uncertain:
      step_height: {params: reference_gen/step.high, value: {uniform: [0.001, 0.02]}}
      step_ramp: {params: reference_gen/step.ramp_time, value: {uniform: [0.5, 2.0]}}
      step_period: {params: reference_gen/step.period, value: {uniform: [4.0, 10.0]}}
uncertain:
  command_delay: {params: hydraulic_plant/command_delay, value: {fixed: 1}}
  load_mass: {params: hydraulic_plant/load_mass, value: {fixed: 24.0}}
  bulk_modulus: {params: hydraulic_plant/bulk_modulus, value: {fixed: 8.4e8}}
  flow_gain: {params: hydraulic_plant/flow_gain, factor: {fixed: 1.1}}
  supply_pressure: {params: hydraulic_plant/supply_pressure, value: {fixed: 11.0e6}}
  internal_leakage:
    params: [hydraulic_plant/internal_leakage.offset, hydraulic_plant/internal_leakage.amplitude]
    factor: {fixed: 0.0}
  load_force: {params: hydraulic_plant/load_force.offset, value: {uniform: [0.0, 1500.0]}}
  load_force_amplitude: {params: hydraulic_plant/load_force.amplitude, value: {uniform: [0.0, 200.0]}}
  viscous_friction:
    params: [hydraulic_plant/viscous_friction.offset, hydraulic_plant/viscous_friction.amplitude]
    factor: {uniform: [0.5, 2.0]}
  coulomb_friction:
    params: [hydraulic_plant/coulomb_friction.offset, hydraulic_plant/coulomb_friction.amplitude]
    factor: {uniform: [0.5, 2.0]}
  stribeck_friction:
    params: [hydraulic_plant/stribeck_friction.offset, hydraulic_plant/stribeck_friction.amplitude]
    factor: {uniform: [0.5, 2.0]}
