# Unitree Go2 (example-robot-data's description, 15 kg): the foot frames sit at the foot balls'
# centres (r = 2.2 cm)
name: go2
urdf: example-robot-data:go2_description/urdf/go2.urdf
base_frame: base
imu_frame: imu
feet:
  - {name: LF, frame: FL_foot, radius: 0.022}
  - {name: LH, frame: RL_foot, radius: 0.022}
  - {name: RF, frame: FR_foot, radius: 0.022}
  - {name: RH, frame: RR_foot, radius: 0.022}
standing_height: 0.30
foot_spread: [0.0, 0.02]
