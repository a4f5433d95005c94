# The default preset's prescribed bound against the accuracy it prescribes: AAPPC with the
# default gains and Phi_1's final value from 570 um (the default) down to 10 um, over the
# envelope of config/studies/envelope.yaml (same ranges and seed, fewer draws). A run
# succeeds when every bound holds (bound_policy = fault ends a run at the first violation).
# Regenerate docs/IDENTIFICATION_BOUNDS.md with
#   scripts/study.sh --spec config/studies/phi1_envelope.yaml --out out/phi1_envelope --report docs/IDENTIFICATION_BOUNDS.md
name: phi1_envelope
preset: default
duration: 40.0
steady_window: 10.0
seed: 20261215
draws: 16
corners: 8
nominal: true
controllers:
  phi1_570um: {controller_type: aappc}
  phi1_200um: {controller_type: aappc, set: {phi1_final: 2.0e-4}}
  phi1_100um: {controller_type: aappc, set: {phi1_final: 1.0e-4}}
  phi1_50um: {controller_type: aappc, set: {phi1_final: 5.0e-5}}
  phi1_20um: {controller_type: aappc, set: {phi1_final: 2.0e-5}}
  phi1_10um: {controller_type: aappc, set: {phi1_final: 1.0e-5}}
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
  bins: 4
