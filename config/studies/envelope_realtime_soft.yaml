# The realtime timing's flow scale of the valve on the other side: every vertex of
# the softest face of the envelope (45 kg, 560 MPa, flow gain x0.9, 9 MPa, leakage x3; load,
# load sine, friction and the references' height, ramp, period, amplitude and frequency at their
# corners), with the plant applying command k from k + 1 on and the law compensating it. Labels:
# the default (on-line flow scale), *_nominal_valve (the model's nominal valve,
# delay_compensation_adaptation 0, the default before). docs/CONTROLLER.md, "The realtime
# timing", quotes
#   scripts/study.sh --spec config/studies/envelope_realtime_soft.yaml --out out/envelope_realtime_soft
name: envelope_realtime_soft
preset: default
duration: 40.0
steady_window: 10.0
seed: 20261222
draws: 1
corners: all
nominal: false
# The predictor starts from the nominal load (delay_compensation_start: nominal), as these
# results were measured before the at-rest start became the default (docs/CONTROLLER.md,
# "The controller's front end").
controllers:
  aappc: {controller_type: aappc, set: {delay_compensation: 1, delay_compensation_start: nominal}}
  aac: {controller_type: aac, set: {delay_compensation: 1, delay_compensation_start: nominal}}
  aappc_nominal_valve: {controller_type: aappc, set: {delay_compensation: 1, delay_compensation_adaptation: 0.0, delay_compensation_start: nominal}}
  aac_nominal_valve: {controller_type: aac, set: {delay_compensation: 1, delay_compensation_adaptation: 0.0, delay_compensation_start: nominal}}
scenarios:
  sine:
    set: {scenario: sine, sine.offset: 0.0}
    uncertain:
      sine_amplitude: {params: reference_gen/sine.amplitude, value: {uniform: [0.001, 0.015]}}
      sine_frequency: {params: reference_gen/sine.frequency, value: {uniform: [0.25, 1.0]}}
  multisine:
    set: {scenario: multisine}
  step:
    set: {scenario: step, step.low: 0.0}
    uncertain:
      step_height: {params: reference_gen/step.high, value: {uniform: [0.001, 0.02]}}
      step_ramp: {params: reference_gen/step.ramp_time, value: {uniform: [0.5, 2.0]}}
      step_period: {params: reference_gen/step.period, value: {uniform: [4.0, 10.0]}}
uncertain:
  command_delay: {params: hydraulic_plant/command_delay, value: {fixed: 1}}
  load_mass: {params: hydraulic_plant/load_mass, value: {fixed: 45.0}}
  bulk_modulus: {params: hydraulic_plant/bulk_modulus, value: {fixed: 5.6e8}}
  flow_gain: {params: hydraulic_plant/flow_gain, factor: {fixed: 0.9}}
  supply_pressure: {params: hydraulic_plant/supply_pressure, value: {fixed: 9.0e6}}
  internal_leakage:
    params: [hydraulic_plant/internal_leakage.offset, hydraulic_plant/internal_leakage.amplitude]
    factor: {fixed: 3.0}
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
