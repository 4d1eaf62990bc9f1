# ODRI Solo 12 (example-robot-data's description, 2.5 kg). The URDF's joint limits are
# placeholders (±10 rad, 1000 N m): the effort limit is the actuator's (0.025 N m/A × 9:1 × 12 A),
# the velocity limit its motor's no-load speed through the gearbox
name: solo12
urdf: example-robot-data:solo_description/robots/solo12.urdf
base_frame: base_link
imu_frame: base_link
feet:
  - {name: LF, frame: FL_FOOT, radius: 0.016}
  - {name: LH, frame: HL_FOOT, radius: 0.016}
  - {name: RF, frame: FR_FOOT, radius: 0.016}
  - {name: RH, frame: HR_FOOT, radius: 0.016}
standing_height: 0.24
foot_spread: [0.0, 0.04]
# fore knees back, hind knees forward (Solo's usual stand)
q_seed: [0.0, 0.8, -1.6, 0.0, -0.8, 1.6, 0.0, 0.8, -1.6, 0.0, -0.8, 1.6]
effort_limit: 2.7
velocity_limit: 30.0
