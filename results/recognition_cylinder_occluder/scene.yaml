# The protocol's occluder replaced by the orange cylinder (models/scene/occluder_cylinder.sdf, r 0.04 m, 0.2 m tall) at the same place.
occluder: {shape: cylinder, xyz: [-0.07, 0.05, 0.08], yaw_deg: 90}
