# ANYbotics ANYmal B (example-robot-data's simple description, 30 kg): the foot sphere (r = 3.1 cm)
# sits 2.325 cm above the FOOT frame. The URDF's ±9.42 rad position ranges are its own.
name: anymal_b
urdf: example-robot-data:anymal_b_simple_description/robots/anymal.urdf
base_frame: base
imu_frame: imu_link
feet:
  - {name: LF, frame: LF_FOOT, radius: 0.031, offset: [0.0, 0.0, 0.02325]}
  - {name: LH, frame: LH_FOOT, radius: 0.031, offset: [0.0, 0.0, 0.02325]}
  - {name: RF, frame: RF_FOOT, radius: 0.031, offset: [0.0, 0.0, 0.02325]}
  - {name: RH, frame: RH_FOOT, radius: 0.031, offset: [0.0, 0.0, 0.02325]}
standing_height: 0.48
foot_spread: [0.0, 0.04]
# ANYmal's X stance: fore knees back, hind knees forward
q_seed: [-0.1, 0.7, -1.0, -0.1, -0.7, 1.0, 0.1, 0.7, -1.0, 0.1, -0.7, 1.0]
