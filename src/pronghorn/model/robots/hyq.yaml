# IIT HyQ (example-robot-data's description without sensors, 87 kg): the foot frames sit at the
# foot balls' centres (r = 2.175 cm)
name: hyq
urdf: example-robot-data:hyq_description/robots/hyq_no_sensors.urdf
base_frame: base_link
imu_frame: trunk_imu
feet:
  - {name: LF, frame: lf_foot, radius: 0.02175}
  - {name: LH, frame: lh_foot, radius: 0.02175}
  - {name: RF, frame: rf_foot, radius: 0.02175}
  - {name: RH, frame: rh_foot, radius: 0.02175}
standing_height: 0.66
foot_spread: [0.0, 0.08]
