format: 1
name: panda
description: Franka Emika Panda, 7 joints + 2 fingers (pybullet's franka_panda URDF and meshes)
urdf: python://pybullet_data/franka_panda/panda.urdf
package_dirs: [python://pybullet_data/franka_panda]
joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
home: [0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398]
frames:
  flange: {link: panda_link8}
  tcp: {link: panda_grasptarget}
gripper:
  max_opening: 0.08
  joints:
    - {name: panda_finger_joint1, scale: 0.5}
    - {name: panda_finger_joint2, scale: 0.5}
visual_links: [panda_link0, panda_link1, panda_link2, panda_link3, panda_link4, panda_link5,
               panda_link6, panda_link7, panda_hand, panda_leftfinger, panda_rightfinger]
collision:
  allowed_pairs: [[panda_leftfinger, panda_rightfinger]]
  table_height: 0.0
  table_ignore: [panda_link0]
# OpenCV camera axes (z forward, y down); poses in the base frame, or in the attach_to link
cameras:
  - name: left
    fovy: 50
    position: [0.5, 0.9, 0.55]
    look_at: [0.45, 0.0, 0.2]
  - name: right
    fovy: 50
    position: [0.5, -0.9, 0.55]
    look_at: [0.45, 0.0, 0.2]
  - name: wrist
    attach_to: panda_hand
    fovy: 75
    # on the hand, 8 cm off its axis, looking at the grasp point between the fingers
    pose: [[0.0, -0.7282, -0.685365, 0.08],
           [1.0, 0.0, 0.0, 0.0],
           [0.0, -0.685365, 0.7282, 0.02],
           [0.0, 0.0, 0.0, 1.0]]
