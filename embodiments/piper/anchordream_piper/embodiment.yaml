format: 1
name: piper
description: AgileX PiPER, 6 revolute joints from the vendor modified-DH table, 2-finger parallel gripper
urdf: description/piper.urdf
mjcf: description/piper.xml
joints: [joint1, joint2, joint3, joint4, joint5, joint6]
home: [0.0, 1.0, -1.0, 0.0, 0.5, 0.0]
frames:
  flange: {link: link6}
  tcp: {link: link6, xyz: [0.0, 0.0, 0.125]}
gripper:
  max_opening: 0.07
  joints:
    - {name: joint7, scale: 0.5}
    - {name: joint8, scale: -0.5}
visual_links: [base_link, link1, link2, link3, link4, link5, link6, link7, link8]
collision:
  allowed_pairs: []
  table_height: 0.0
  table_ignore: [base_link]
cameras: []
