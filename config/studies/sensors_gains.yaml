# AAPPC gains for the sensors of config/studies/sensors.yaml (1 um encoder, 20 kPa pressure
# noise, estimated velocity): the default preset against the best four of a grid over
# k1 (550-850), k2 (400-650) and the observer bandwidth (500-700 rad/s) that was searched on
# noise seeds 1-5; checked here on 40 other seeds (100-139). See docs/MODEL.md, "Sensors".
#   scripts/study.sh --spec config/studies/sensors_gains.yaml --out out/sensors_gains
name: sensors_gains
preset: default
duration: 40.0
steady_window: 10.0
seed: 20261216
draws: 1
corners: none
nominal: false
controllers:
  default:
    controller_type: aappc
    set:
      velocity_source: estimated
  k650_650_b500:
    controller_type: aappc
    set:
      velocity_source: estimated
      k1: 650.0
      k2: 650.0
      velocity_observer.bandwidth: 500.0
  k650_550_b600:
    controller_type: aappc
    set:
      velocity_source: estimated
      k1: 650.0
      k2: 550.0
      velocity_observer.bandwidth: 600.0
  k550_550_b500:
    controller_type: aappc
    set:
      velocity_source: estimated
      k1: 550.0
      k2: 550.0
      velocity_observer.bandwidth: 500.0
  k650_600_b550:
    controller_type: aappc
    set:
      velocity_source: estimated
      k1: 650.0
      k2: 600.0
      velocity_observer.bandwidth: 550.0
scenarios:
  case1:
    set:
      scenario: step
  case2:
    set:
      scenario: sine
uncertain:
  encoder_resolution:
    params: hydraulic_plant/sensor.position_resolution
    value:
      fixed: 1.0e-06
  pressure_noise:
    params: hydraulic_plant/sensor.pressure_noise_std
    value:
      fixed: 2.0e4
  noise_seed:
    params: hydraulic_plant/sensor.seed
    value:
      grid:
      - 100
      - 101
      - 102
      - 103
      - 104
      - 105
      - 106
      - 107
      - 108
      - 109
      - 110
      - 111
      - 112
      - 113
      - 114
      - 115
      - 116
      - 117
      - 118
      - 119
      - 120
      - 121
      - 122
      - 123
      - 124
      - 125
      - 126
      - 127
      - 128
      - 129
      - 130
      - 131
      - 132
      - 133
      - 134
      - 135
      - 136
      - 137
      - 138
      - 139
