# The velocity observer's bandwidth with the sensors of config/studies/sensors.yaml (1 um
# encoder, 20 kPa pressure noise, estimated velocity; the observer of ppc_controller/velocity.py,
# model pressure). The default, 1500 rad/s, was chosen from the same sweep on noise seeds 1-20;
# this spec checks it on 20 other seeds (100-119). See docs/MODEL.md, "Sensors".
#   scripts/study.sh --spec config/studies/sensors_bandwidth.yaml --out out/sensors_bandwidth
name: sensors_bandwidth
preset: default
duration: 40.0
steady_window: 10.0
seed: 20261216
draws: 1
corners: none
nominal: false
controllers:
  aappc_300: {controller_type: aappc, set: {velocity_source: estimated, velocity_observer.bandwidth: 300.0}}
  aappc_500: {controller_type: aappc, set: {velocity_source: estimated, velocity_observer.bandwidth: 500.0}}
  aappc_800: {controller_type: aappc, set: {velocity_source: estimated, velocity_observer.bandwidth: 800.0}}
  aappc_1200: {controller_type: aappc, set: {velocity_source: estimated, velocity_observer.bandwidth: 1200.0}}
  aappc_1500: {controller_type: aappc, set: {velocity_source: estimated, velocity_observer.bandwidth: 1500.0}}
  aappc_2000: {controller_type: aappc, set: {velocity_source: estimated, velocity_observer.bandwidth: 2000.0}}
  aappc_3000: {controller_type: aappc, set: {velocity_source: estimated, velocity_observer.bandwidth: 3000.0}}
  aappc_5000: {controller_type: aappc, set: {velocity_source: estimated, velocity_observer.bandwidth: 5000.0}}
  aac_800: {controller_type: aac, set: {velocity_source: estimated, velocity_observer.bandwidth: 800.0}}
  aac_1500: {controller_type: aac, set: {velocity_source: estimated, velocity_observer.bandwidth: 1500.0}}
  pid_800: {controller_type: pid, set: {velocity_source: estimated, velocity_observer.bandwidth: 800.0}}
  pid_1500: {controller_type: pid, set: {velocity_source: estimated, velocity_observer.bandwidth: 1500.0}}
scenarios:
  case1: {set: {scenario: step}}
  case2: {set: {scenario: sine}}
uncertain:
  encoder_resolution: {params: hydraulic_plant/sensor.position_resolution, value: {fixed: 1.0e-6}}
  pressure_noise: {params: hydraulic_plant/sensor.pressure_noise_std, value: {fixed: 2.0e4}}
  noise_seed:
    params: hydraulic_plant/sensor.seed
    value: {grid: [100, 101, 102, 103, 104, 105, 106, 107, 108, 109, 110, 111, 112, 113, 114, 115, 116, 117, 118, 119]}
