# The protocol's occluder mirrored across the home view's plane (y -> -y): same distance, other side.
occluder: {shape: panel, xyz: [-0.07, -0.05, 0.08], yaw_deg: 90}
