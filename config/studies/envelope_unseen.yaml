# A second check of the envelope of config/studies/envelope.yaml on points no search was scored
# on (seed 777, 64 random corners and 300 draws per scenario): the default (the adopted candidate
# of docs/records/tuning/adopted.json) against the default before it (labels *_previous; its
# record is listed in docs/records/README.md), for AAPPC and AAC. docs/CONTROLLER.md, "Every vertex of the envelope", quotes it:
#   scripts/study.sh --spec config/studies/envelope_unseen.yaml --out out/envelope_unseen
name: envelope_unseen
preset: default
duration: 40.0
steady_window: 10.0
seed: 777
draws: 300
corners: 64
nominal: true
controllers:
  aappc: {controller_type: aappc}
  aappc_previous: {controller_type: aappc, set: &previous {k1: 302.0, k2: 342.0, k3: 1670.0, phi1_initial: 0.000787, phi2_initial: 0.178, phi3_initial: 269.0, adaptation_rate_1: 31000000.0, adaptation_rate_2: 2910.0, adaptation_rate_3: 112000.0, adaptation_rate_4: 3090.0, adaptation_rate_6: 225000.0, robust_gain_2: 0.0375, robust_gain_3: 51.4, filter_gain_1: 2860.0, filter_gain_2: 6410.0, phi1_final: 0.0003935, phi2_final: 0.07265306122448979, phi3_final: 129.95169082125605, adaptation_rate_5: 9.56e-25}}
  aac: {controller_type: aac}
  aac_previous: {controller_type: aac, set: *previous}
scenarios:
  step:
    set: {scenario: step, step.low: 0.0}
    uncertain:
      step_height: {params: reference_gen/step.high, value: {uniform: [0.001, 0.02]}}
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

