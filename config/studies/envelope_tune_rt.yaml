# A tuning spec that also scores the realtime timing: the scenarios of envelope_tune_r11.yaml
# (48 random corners and 4 draws, seed 43) and the same three with the plant applying command k
# from k + 1 on and the law compensating it (command_delay = delay_compensation = 1, as
# launch.sh --mode realtime runs them), predicting with the nominal valve
# (delay_compensation_adaptation 0) as they were searched: the flow scale came later
# (docs/CONTROLLER.md, "The realtime timing").
name: envelope_tune_rt
preset: default
duration: 40.0
steady_window: 10.0
seed: 43
draws: 4
corners: 48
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
  step_rt:
    set: {scenario: step, step.low: 0.0}
    uncertain:
      command_delay: {params: hydraulic_plant/command_delay, value: {fixed: 1}}
      delay_compensation: {params: ppc_controller/delay_compensation, value: {fixed: 1}}
      nominal_valve: {params: ppc_controller/delay_compensation_adaptation, value: {fixed: 0.0}}
      step_height: {params: reference_gen/step.high, value: {uniform: [0.001, 0.02]}}
      step_ramp: {params: reference_gen/step.ramp_time, value: {uniform: [0.5, 2.0]}}
      step_period: {params: reference_gen/step.period, value: {uniform: [4.0, 10.0]}}
  sine_rt:
    set: {scenario: sine, sine.offset: 0.0}
    uncertain:
      command_delay: {params: hydraulic_plant/command_delay, value: {fixed: 1}}
      delay_compensation: {params: ppc_controller/delay_compensation, value: {fixed: 1}}
      nominal_valve: {params: ppc_controller/delay_compensation_adaptation, value: {fixed: 0.0}}
      sine_amplitude: {params: reference_gen/sine.amplitude, value: {uniform: [0.001, 0.015]}}
      sine_frequency: {params: reference_gen/sine.frequency, value: {uniform: [0.25, 1.0]}}
  multisine_rt:
    set: {scenario: multisine}
    uncertain:
      command_delay: {params: hydraulic_plant/command_delay, value: {fixed: 1}}
      delay_compensation: {params: ppc_controller/delay_compensation, value: {fixed: 1}}
      nominal_valve: {params: ppc_controller/delay_compensation_adaptation, value: {fixed: 0.0}}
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

