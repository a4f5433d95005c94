# The real axis under the realtime timing: config/studies/envelope_real.yaml (same seed,
# draws, corners, plant and reference ranges) with the plant applying command k from k + 1 on
# (command_delay 1), as launch.sh --mode realtime runs it. The controllers predict two
# samples: the command delay and the valve-lag term's sample (delay_compensation 2;
# docs/CONTROLLER.md, "The valve-lag term"). The sensors are on time here: a late sensor
# would make three samples, more than the prediction covers. Regenerate
# docs/ROBUSTNESS_REAL_REALTIME.md with
#   scripts/study.sh --spec config/studies/envelope_real_realtime.yaml --out out/envelope_real_realtime --report docs/ROBUSTNESS_REAL_REALTIME.md
name: envelope_real_realtime
preset: default
duration: 40.0
steady_window: 10.0
seed: 20261215
draws: 120
corners: 24
nominal: false  # the valve is always on here (its nominal, the preset, is off)
controllers:
  aappc: {controller_type: aappc, set: {delay_compensation: 2}}
  aac: {controller_type: aac, set: {delay_compensation: 2}}
  pid: {controller_type: pid, set: {delay_compensation: 2}}
  backstepping: {controller_type: backstepping, set: {delay_compensation: 2}}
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
  # the real axis
  valve_bandwidth:
    params: [hydraulic_plant/valve.natural_frequency, ppc_controller/valve_compensation.natural_frequency]
    value: {uniform: [60.0, 300.0]}
  valve_damping:
    params: [hydraulic_plant/valve.damping_ratio, ppc_controller/valve_compensation.damping]
    value: {uniform: [0.5, 0.9]}
  # the references' peak flow A |r'| is at most 9e-4 m^2 * 0.094 m/s = 8.5e-5 m^3/s (a 15 mm
  # sine at 1 Hz); the relief valve cracks at 9.9 MPa, so the idle supply is 10.0-10.07 MPa
  pump_flow: {params: hydraulic_plant/supply.pump_flow, value: {uniform: [1.0e-4, 1.7e-4]}}
  relief_pressure: {params: hydraulic_plant/supply.relief_pressure, value: {fixed: 9.9e6}}
  cavitation: {params: hydraulic_plant/oil.cavitation, value: {fixed: true}}
  air_fraction: {params: hydraulic_plant/oil.air_fraction, value: {uniform: [0.0, 0.02]}}
  oil_temperature: {params: hydraulic_plant/oil.temperature, value: {uniform: [20.0, 60.0]}}
  # the sensors on time (a late one would need a third sample of prediction), kept as a
  # quantity so that every other quantity's draws are those of envelope_real
  sensor_delay:
    params: [hydraulic_plant/sensor.delay, ppc_controller/measurement_delay]
    value: {choice: [0]}
  # the realtime timing: command k acts from sample k + 1 on
  command_delay: {params: hydraulic_plant/command_delay, value: {fixed: 1}}
figures:
  success_grid: [valve_bandwidth, valve_damping]
  bins: 6
