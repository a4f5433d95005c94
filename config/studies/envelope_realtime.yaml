# The envelope of config/studies/envelope.yaml (same seed, draws and corners) with the realtime
# timing: the plant applies command k from k + 1 on (command_delay 1) and the controllers
# compensate it (delay_compensation 1, with the on-line flow scale of the valve), as
# launch.sh --mode realtime runs them; labels *_nominal_valve predict with the model's nominal
# valve (delay_compensation_adaptation 0, the default before). Regenerate
# docs/ROBUSTNESS_REALTIME.md with
#   scripts/study.sh --spec config/studies/envelope_realtime.yaml --out out/envelope_realtime --report docs/ROBUSTNESS_REALTIME.md
name: envelope_realtime
preset: default
duration: 40.0
steady_window: 10.0
seed: 20261215
draws: 120
corners: 24
nominal: true
# The predictor starts from the nominal load (delay_compensation_start: nominal), as these
# results were measured before the at-rest start became the default (docs/CONTROLLER.md,
# "The controller's front end").
controllers:
  aappc: {controller_type: aappc, set: {delay_compensation: 1, delay_compensation_start: nominal}}
  aac: {controller_type: aac, set: {delay_compensation: 1, delay_compensation_start: nominal}}
  aappc_nominal_valve: {controller_type: aappc, set: {delay_compensation: 1, delay_compensation_adaptation: 0.0, delay_compensation_start: nominal}}
  aac_nominal_valve: {controller_type: aac, set: {delay_compensation: 1, delay_compensation_adaptation: 0.0, delay_compensation_start: nominal}}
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
  command_delay: {params: hydraulic_plant/command_delay, value: {fixed: 1}}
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
