"""The occluder beside the object: where it stands, and that it is clear of the object.

``OccluderParams.xyz`` puts the occluder at a fixed place in the world (the default: 7 cm
from the turntable's axis, towards the home view). An object wider than that, or a box
turned by the platform so that a corner sweeps towards it, would have the occluder standing
*inside* it: a scene no camera could see (the renderer draws both, the recognizer sees a
mixture, and the protocol's occlusion rows would measure nothing real). So, with
``OccluderParams.min_gap_m`` set (the default, 1 cm), :func:`place_occluder` moves the
occluder horizontally away from the turntable's axis, along the axis-to-occluder direction,
just far enough that Drake's signed distance between the two collision geometries (a mesh's is
its convex hull: conservative for a concave object) is at least the gap; where it is already
clear it stays at ``xyz``. With ``min_gap_m: null`` it always stays at ``xyz`` and
:func:`place_occluder` refuses an overlap, naming the fields to change.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import DiagramBuilder

from av_drake.paths import models_dir
from av_drake.station.objects import object_body_name, object_sdf

#: The farthest the occluder is moved (m): beyond it the scene is refused.
MAX_SHIFT_M = 1.0


def _occluder_sdf(shape: str):
    return str(models_dir() / "scene" / f"occluder_{shape}.sdf")


def _pose(occluder, xyz) -> RigidTransform:
    return RigidTransform(RotationMatrix.MakeZRotation(math.radians(occluder.yaw_deg)), np.asarray(xyz, float))


def _distance_fn(spec, X_W_top, occluder):
    """d(xyz): signed distance (m) between the object at ``X_W_top`` and the occluder at ``xyz``,
    from a scratch plant holding only the two (no renderer)."""
    builder = DiagramBuilder()
    plant = builder.AddSystem(MultibodyPlant(0.0))
    scene_graph = builder.AddSystem(SceneGraph())
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    builder.Connect(plant.get_geometry_pose_output_port(), scene_graph.get_source_pose_port(plant.get_source_id()))
    builder.Connect(scene_graph.get_query_output_port(), plant.get_geometry_query_input_port())
    parser = Parser(plant)
    (obj,) = parser.AddModelsFromString(object_sdf(spec), "sdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("__model__", obj), X_W_top)
    (occ,) = parser.AddModels(_occluder_sdf(occluder.shape))
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    sg_context = scene_graph.GetMyContextFromRoot(context)
    body = plant.get_body(plant.GetBodyIndices(occ)[0])
    a = list(plant.GetCollisionGeometriesForBody(plant.GetBodyByName(object_body_name(spec))))
    b = list(plant.GetCollisionGeometriesForBody(body))

    def distance(xyz) -> float:
        plant.SetFreeBodyPose(plant_context, body, _pose(occluder, xyz))
        query = scene_graph.get_query_output_port().Eval(sg_context)
        return min(query.ComputeSignedDistancePairClosestPoints(i, j).distance for i in a for j in b)
    return distance


def place_occluder(occluder, spec, X_W_top: RigidTransform, platform_angle_deg: float = 0.0) -> tuple:
    """(xyz, clearance): where the occluder stands (world, m) and how far it is from the object
    ``spec`` on the turntable (m, Drake's signed distance): ``occluder.xyz``, moved away from the
    turntable's axis (the z axis through ``X_W_top``) until it is ``occluder.min_gap_m`` clear
    (module notes). Without a gap it stays at ``xyz``, and an overlap is a ValueError naming the
    occluder's fields (``platform_angle_deg`` only names the turn in it)."""
    xyz = [float(v) for v in occluder.xyz]
    distance = _distance_fn(spec, X_W_top, occluder)
    d = distance(xyz)
    if occluder.min_gap_m is None:
        if d < 0:
            raise ValueError(
                f"scenario field occluder.xyz={xyz!r} (shape {occluder.shape!r}, yaw_deg {occluder.yaw_deg!r}, "
                f"min_gap_m None): the occluder overlaps the object {spec.name!r} by {-100 * d:.1f} cm at "
                f"platform angle {platform_angle_deg:g} deg; move it farther from the turntable's axis, or set "
                "occluder.min_gap_m (it then moves itself clear)")
        return xyz, d
    gap = float(occluder.min_gap_m)
    if d >= gap:
        return xyz, d
    radial = np.array(xyz[:2]) - X_W_top.translation()[:2]
    if np.linalg.norm(radial) < 1e-9:
        raise ValueError(f"scenario field occluder.xyz={xyz!r} stands on the turntable's axis, inside the object "
                         f"{spec.name!r}: put it beside the object")
    radial /= np.linalg.norm(radial)

    def moved(s):
        return [float(xyz[0] + s * radial[0]), float(xyz[1] + s * radial[1]), xyz[2]]
    lo, hi = 0.0, 0.01
    while distance(moved(hi)) < gap:
        lo, hi = hi, 2.0 * hi
        if hi > MAX_SHIFT_M:
            raise ValueError(f"scenario field occluder.xyz={xyz!r}: no place within {MAX_SHIFT_M} m along the "
                             f"direction from the turntable's axis is {gap} m clear of the object {spec.name!r}")
    for _ in range(30):  # bisection to 1e-11 m of the first clear shift
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if distance(moved(mid)) < gap else (lo, mid)
    return moved(hi), distance(moved(hi))


def occluder_clearance(station) -> float | None:
    """The smallest signed distance (m; < 0: overlap) between the occluder's and the object's
    collision geometries in ``station``'s default context (the built scene, measured again: the
    tests' check of :func:`place_occluder`); None without an occluder."""
    plant, scene_graph = station.plant, station.scene_graph
    bodies = [plant.get_body(BodyIndex(i)) for i in range(plant.num_bodies())]
    occluder = [g for b in bodies if plant.GetModelInstanceName(b.model_instance()).startswith("occluder_")
                for g in plant.GetCollisionGeometriesForBody(b)]
    obj = plant.GetCollisionGeometriesForBody(plant.GetBodyByName(object_body_name(station.object_spec)))
    if not occluder or not obj:
        return None
    context = station.CreateDefaultContext()
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    return min(query.ComputeSignedDistancePairClosestPoints(a, b).distance for a in obj for b in occluder)
