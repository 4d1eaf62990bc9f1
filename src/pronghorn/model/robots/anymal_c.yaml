# ANYbotics ANYmal C (example-robot-data's simple description): the robot of Xin et al. (2020).
name: anymal_c
urdf: example-robot-data:anymal_c_simple_description/urdf/anymal.urdf
base_frame: base
imu_frame: imu_link
# the foot sphere (r = 3 cm) sits 2.25 cm above the FOOT frame: its centre is the contact point
feet:
  - {name: LF, frame: LF_FOOT, radius: 0.03, offset: [0.0, 0.0, 0.0225]}
  - {name: LH, frame: LH_FOOT, radius: 0.03, offset: [0.0, 0.0, 0.0225]}
  - {name: RF, frame: RF_FOOT, radius: 0.03, offset: [0.0, 0.0, 0.0225]}
  - {name: RH, frame: RH_FOOT, radius: 0.03, offset: [0.0, 0.0, 0.0225]}
# two short struts under the front of the torso, ending in 2 cm spheres whose bottoms are 19 cm
# below the base box (room for the folded legs when prone)
prongs:
  - {name: prong_left, frame: base, radius: 0.02, offset: [0.22, 0.09, -0.26]}
  - {name: prong_right, frame: base, radius: 0.02, offset: [0.22, -0.09, -0.26]}
# the base's height over flat ground at the stand [m]
standing_height: 0.54
# the stand, in the model's joint order (given: the paper's posture; without it, found by inverse
# kinematics for standing_height) (LF, LH, RF, RH; HAA, HFE, KFE each)
q_stand: [-0.1, 0.7, -1.0, -0.1, -0.7, 1.0, 0.1, 0.7, -1.0, 0.1, -0.7, 1.0]
# the front wide-angle camera's place, modelled as a pinhole (a real one's lens is wider and needs
# its distortion model); the thermal camera beside it, at its frame too
cameras:
  - {name: head, frame: wide_angle_camera_front_camera_parent, width: 640, height: 480, fovy_deg: 40.0, kind: rgb}
  - {name: thermal, frame: wide_angle_camera_front_camera_parent, width: 320, height: 240, fovy_deg: 50.0, kind: thermal}
