format: 1
name: piper
description: AgileX PiPER, 6 revolute joints from the vendor modified-DH table, 2-finger parallel gripper
urdf: description/piper.urdf
mjcf: description/piper.xml
joints: [joint1, joint2, joint3, joint4, joint5, joint6]
# ours, not a vendor value: a ready pose above the table (the vendor's rest pose is q = 0)
home: [0.0, 1.0, -1.0, 0.0, 0.5, 0.0]
frames:
  flange: {link: link6}
  # the end point of the official gripper, 145 mm along J6's z (piper_sdk demo/V2/piper_read_tcp_pose.py)
  tcp: {link: link6, xyz: [0.0, 0.0, 0.145]}
gripper:
  max_opening: 0.07  # piper_sdk piper_param_manager.py gripper_range [0, 0.07] m
  joints:
    - {name: joint7, scale: 0.5}
    - {name: joint8, scale: -0.5}
visual_links: [base_link, link1, link2, link3, link4, link5, link6, link7, link8]
collision:
  # the fingers touch when the gripper is closed
  allowed_pairs: [[link7, link8]]
  table_height: 0.0
  table_ignore: [base_link]
# OpenCV camera axes (z forward, y down); poses in the base frame, or in the attach_to link
cameras:
  - name: front
    fovy: 55
    position: [0.85, 0.45, 0.55]
    look_at: [0.25, 0.0, 0.15]
  - name: wrist
    attach_to: link6
    fovy: 75
    # 7 cm off the flange axis, looking at the TCP at the finger tips
    pose: [[0.0, -0.8320503, 0.5547002, -0.07],
           [1.0, 0.0, 0.0, 0.0],
           [0.0, 0.5547002, 0.8320503, 0.04],
           [0.0, 0.0, 0.0, 1.0]]
