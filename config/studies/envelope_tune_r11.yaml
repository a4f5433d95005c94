# The tuning spec of docs/tuning_robust_r11.json: the envelope of config/studies/envelope.yaml
# with 96 random corners and 8 draws per scenario on another seed (41) than r9/r10's (31);
# AAPPC and AAC with the preset as it is (backward-Euler command filters, the leakage estimate
# theta_5 adapted), AAC as the search's guard.
name: envelope_tune_r11
preset: default
duration: 40.0
steady_window: 10.0
seed: 41
draws: 8
corners: 96
nominal: true
controllers:
  aappc: {controller_type: aappc}
  # scripts/tune.sh --guard aac: AAC shares the preset and must still run every case
  aac: {controller_type: aac}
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

