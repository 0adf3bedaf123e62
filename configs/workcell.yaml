# The workcell the appliance watches (shared/design/workcell.md).
# All positions are in the design frame, metres: origin at the lower-left corner of the
# wall frame's bounding box, x right, y up the drawing, z up from the table top (z = 0).
# The reference frame covers x 0..6.096, y 0..2.467; markers sit on the table outside it.
aruco_dictionary: DICT_4X4_50
marker_size_m: 0.15
markers:
  - {id: 0, center: [-0.20, -0.20]}
  - {id: 1, center: [3.05, -0.22]}
  - {id: 2, center: [6.30, -0.20]}
  - {id: 3, center: [6.30, 2.67]}
  - {id: 4, center: [3.05, 2.69]}
  - {id: 5, center: [-0.20, 2.67]}
table:
  x_range: [-0.40, 6.50]
  y_range: [-0.42, 2.89]
  height_m: 0.80
camera:
  height_m: 3.8
  target: [3.048, 1.2336]
  yaw_deg: 0.0
  tilt_deg: 0.0
  width: 1280
  height: 720
  fx: 640.0
  fy: 640.0
  cx: 640.0
  cy: 360.0
  depth_scale: 0.001
# Lumber stacks beside the table (design frame, metres; z = top of the stack above the
# table top). Robots pick from the stack nearest to them that holds the member's type and
# put a member back there when a task is cancelled. `drop: true` marks a safe drop place.
stock:
  - {name: south, center: [3.05, -1.0, 0.0], yaw_deg: 0.0}
  - {name: north, center: [3.05, 3.5, 0.0], yaw_deg: 0.0}
