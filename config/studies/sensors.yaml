# Sensors of the real-time conditions issue: a 1 um position encoder, 20 kPa pressure noise
# (standard deviation, each chamber) and the controllers' velocity estimated from the measured
# position and pressures (ppc_controller/velocity.py, its default observer), on the paper's two
# cases; 20 noise seeds per case (the noise is a pure function of seed, sample and channel).
# Regenerate docs/SENSORS.md with
#   scripts/study.sh --spec config/studies/sensors.yaml --out out/sensors --report docs/SENSORS.md
name: sensors
preset: default
duration: 40.0
steady_window: 10.0
seed: 20261216
draws: 1
corners: none
nominal: false
controllers:
  aappc: {controller_type: aappc, set: {velocity_source: estimated}}
  aac: {controller_type: aac, set: {velocity_source: estimated}}
  pid: {controller_type: pid, set: {velocity_source: estimated}}
scenarios:
  case1: {set: {scenario: step}}
  case2: {set: {scenario: sine}}
uncertain:
  encoder_resolution: {params: hydraulic_plant/sensor.position_resolution, value: {fixed: 1.0e-6}}
  pressure_noise: {params: hydraulic_plant/sensor.pressure_noise_std, value: {fixed: 2.0e4}}
  noise_seed:
    params: hydraulic_plant/sensor.seed
    value: {grid: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20]}
