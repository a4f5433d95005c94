# The tuning spec of the default preset (docs/records/tuning/adopted.json): the envelope of config/studies/envelope.yaml
# (32 random corners and 3 draws per scenario, seed 53), three ways:
# * step, sine, multisine: the whole envelope, lockstep timing;
# * *_hard: the face where the envelope's largest M_e lie (docs/ROBUSTNESS_CORNERS.md: load
#   mass 24 kg, Coulomb and Stribeck friction x2), with the hardest reference corner (step:
#   20 mm in 0.5 s; sine: 1 Hz);
# * *_rt: the whole envelope under the realtime timing (the plant applies command k from k + 1
#   on, the law compensates it: command_delay = delay_compensation = 1, as
#   launch.sh --mode realtime runs them); their M_e target is twice the lockstep one. They
#   predict with the nominal valve (delay_compensation_adaptation 0), as they were searched:
#   the flow scale came later (docs/CONTROLLER.md, "The realtime timing").
# AAPPC and AAC with the preset as it is, AAC as the search's guard.
name: tune_default
preset: default
duration: 40.0
steady_window: 10.0
seed: 53
draws: 3
corners: 32
nominal: true
controllers:
  aappc: {controller_type: aappc}
  # scripts/tune.sh --guard aac: AAC shares the preset and must still run every case
  aac: {controller_type: aac}
scenarios:
  step:
    set: {scenario: step, step.low: 0.0}
    uncertain: &step_full
      load_mass: &mass {params: hydraulic_plant/load_mass, value: {uniform: [24.0, 45.0]}}
      coulomb_friction: &coulomb
        params: [hydraulic_plant/coulomb_friction.offset, hydraulic_plant/coulomb_friction.amplitude]
        factor: {uniform: [0.5, 2.0]}
      stribeck_friction: &stribeck
        params: [hydraulic_plant/stribeck_friction.offset, hydraulic_plant/stribeck_friction.amplitude]
        factor: {uniform: [0.5, 2.0]}
      step_height: {params: reference_gen/step.high, value: {uniform: [0.001, 0.02]}}
      step_ramp: {params: reference_gen/step.ramp_time, value: {uniform: [0.5, 2.0]}}
      step_period: {params: reference_gen/step.period, value: {uniform: [4.0, 10.0]}}
  sine:
    set: {scenario: sine, sine.offset: 0.0}
    uncertain: &sine_full
      load_mass: *mass
      coulomb_friction: *coulomb
      stribeck_friction: *stribeck
      sine_amplitude: {params: reference_gen/sine.amplitude, value: {uniform: [0.001, 0.015]}}
      sine_frequency: {params: reference_gen/sine.frequency, value: {uniform: [0.25, 1.0]}}
  multisine:
    set: {scenario: multisine}
    uncertain: &multisine_full
      load_mass: *mass
      coulomb_friction: *coulomb
      stribeck_friction: *stribeck
  step_hard:
    set: {scenario: step, step.low: 0.0, step.high: 0.02, step.ramp_time: 0.5}
    uncertain:
      load_mass: &mass_hard {params: hydraulic_plant/load_mass, value: {fixed: 24.0}}
      coulomb_friction: &coulomb_hard
        params: [hydraulic_plant/coulomb_friction.offset, hydraulic_plant/coulomb_friction.amplitude]
        factor: {fixed: 2.0}
      stribeck_friction: &stribeck_hard
        params: [hydraulic_plant/stribeck_friction.offset, hydraulic_plant/stribeck_friction.amplitude]
        factor: {fixed: 2.0}
      step_period: {params: reference_gen/step.period, value: {uniform: [4.0, 10.0]}}
  sine_hard:
    set: {scenario: sine, sine.offset: 0.0, sine.frequency: 1.0}
    uncertain:
      load_mass: *mass_hard
      coulomb_friction: *coulomb_hard
      stribeck_friction: *stribeck_hard
      sine_amplitude: {params: reference_gen/sine.amplitude, value: {uniform: [0.001, 0.015]}}
  multisine_hard:
    set: {scenario: multisine}
    uncertain:
      load_mass: *mass_hard
      coulomb_friction: *coulomb_hard
      stribeck_friction: *stribeck_hard
  step_rt:
    set: {scenario: step, step.low: 0.0}
    uncertain:
      <<: *step_full
      command_delay: &delay {params: hydraulic_plant/command_delay, value: {fixed: 1}}
      delay_compensation: &compensation {params: ppc_controller/delay_compensation, value: {fixed: 1}}
      nominal_valve: &nominal_valve {params: ppc_controller/delay_compensation_adaptation, value: {fixed: 0.0}}
  sine_rt:
    set: {scenario: sine, sine.offset: 0.0}
    uncertain:
      <<: *sine_full
      command_delay: *delay
      delay_compensation: *compensation
      nominal_valve: *nominal_valve
  multisine_rt:
    set: {scenario: multisine}
    uncertain:
      <<: *multisine_full
      command_delay: *delay
      delay_compensation: *compensation
      nominal_valve: *nominal_valve
uncertain:
  load_force: {params: hydraulic_plant/load_force.offset, value: {uniform: [0.0, 1500.0]}}
  load_force_amplitude: {params: hydraulic_plant/load_force.amplitude, value: {uniform: [0.0, 200.0]}}
  bulk_modulus: {params: hydraulic_plant/bulk_modulus, value: {uniform: [5.6e8, 8.4e8]}}
  flow_gain: {params: hydraulic_plant/flow_gain, factor: {uniform: [0.9, 1.1]}}
  supply_pressure: {params: hydraulic_plant/supply_pressure, value: {uniform: [9.0e6, 11.0e6]}}
  internal_leakage:
    params: [hydraulic_plant/internal_leakage.offset, hydraulic_plant/internal_leakage.amplitude]
    factor: {uniform: [0.0, 3.0]}
  viscous_friction:
    params: [hydraulic_plant/viscous_friction.offset, hydraulic_plant/viscous_friction.amplitude]
    factor: {uniform: [0.5, 2.0]}
figures:
  success_grid: [load_force, bulk_modulus]
  bins: 6
