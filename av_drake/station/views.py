"""Render the scene from any camera pose, without a robot or a simulation.

Training a recognizer needs thousands of views from poses the arm may not
reach; ``ViewRenderer`` builds the same world as the station (table, platform,
object, optional occluder, lighting preset), minus the arm, and renders it with
the same RenderEngineVtk camera from a free pose.
"""

import dataclasses as dc

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from av_drake.spatial import viewsphere_pose
from av_drake.station.scenario import CameraParams, OccluderParams, Scenario, validate_scenario
from av_drake.station.exposure import EXPOSURE_STOPS, renderer_name, settled_index
from av_drake.station.station import add_scene, make_render_camera, make_scene_graph, object_label


class ViewRenderer:
    """Renders colour images of one object of an object set.

    Parameters
    ----------
    object_set : path of an object-set YAML (None = the built-in set).
    object_name : an object of that set.
    platform_angle_deg, lighting : as in :class:`~av_drake.station.scenario.Scenario`.
    width, height, fov_y_deg : camera intrinsics.
    occluder : optional OccluderParams (enabled ones are added).
    exposure : every light of the preset scaled by this (1: the scenes' own light).
    auto_exposure : render as the station camera's auto exposure settles from the scene's own
        exposure (:mod:`~av_drake.station.exposure`; off: the fixed camera, as training views are);
        ``last_exposure`` is the exposure of the latest ``render``.

    Attributes
    ----------
    object_center : (3,) world centre of the object's bounding box.
    object_size : (3,) extent of the object's bounding box.
    camera_info : the camera's intrinsics (CameraInfo).
    X_W_platform_top : pose of the platform's top face (the object stands on it).
    """

    def __init__(self, *, object_set=None, object_name, platform_angle_deg=0.0,
                 lighting="nominal", width=320, height=240, fov_y_deg=45.0, occluder=None,
                 exposure=1.0, auto_exposure=False):
        scenario = Scenario(
            object_set=str(object_set) if object_set else "",
            object=object_name,
            platform_angle_deg=float(platform_angle_deg),
            lighting=lighting,
            camera=CameraParams(width=width, height=height, fov_y_deg=fov_y_deg),
            occluder=dc.replace(occluder) if occluder is not None else OccluderParams(),
        )
        validate_scenario(scenario)
        self.scenario = scenario
        builder = DiagramBuilder()
        self._stops = EXPOSURE_STOPS if auto_exposure else (0,)
        scene_graph = make_scene_graph(builder, lighting, exposure, exposure_stops=self._stops)
        plant = builder.AddSystem(MultibodyPlant(0.0))
        plant.RegisterAsSourceForSceneGraph(scene_graph)
        info = add_scene(plant, scene_graph, scenario, with_robot=False)
        plant.Finalize()
        self.object_label = object_label(plant, scene_graph, plant.GetModelInstanceByName(info.object_spec.name),
                                         info.object_spec.name)
        builder.Connect(plant.get_geometry_pose_output_port(),
                        scene_graph.get_source_pose_port(plant.get_source_id()))
        self._diagram = builder.Build()
        self._context = self._diagram.CreateDefaultContext()
        self._sg_context = scene_graph.GetMyContextFromRoot(self._context)
        self._scene_graph = scene_graph
        self._world_id = scene_graph.world_frame_id()
        self._color_camera, self._depth_camera = make_render_camera(scenario.camera)
        self._color_cameras = [make_render_camera(scenario.camera, renderer=renderer_name(s))[0] for s in self._stops]
        self.last_exposure = 1.0
        self.object_center = info.object_center_W
        self.object_size = info.object_size
        self.object_spec = info.object_spec
        self.camera_info = self._depth_camera.core().intrinsics()
        self.X_W_platform_top = info.X_W_platform_top

    def _query(self):
        return self._scene_graph.get_query_output_port().Eval(self._sg_context)

    def render(self, X_WC) -> np.ndarray:
        """RGBA image (H, W, 4) uint8 seen by a camera at pose ``X_WC`` (with ``auto_exposure``,
        at the exposure it settles at from the scene's own, as ``AutoExposure.settle``)."""
        images = {}

        def image_at(i):
            if i not in images:
                images[i] = np.array(self._query().RenderColorImage(self._color_cameras[i], self._world_id, X_WC).data,
                                     copy=True)
            return images[i]

        index = settled_index(self._stops.index(0), image_at, len(self._stops))
        self.last_exposure = 2.0 ** self._stops[index]
        return image_at(index)

    def render_label(self, X_WC) -> np.ndarray:
        """Label image (H, W) int; the object's pixels equal ``self.object_label``."""
        image = self._query().RenderLabelImage(self._color_camera, self._world_id, X_WC)
        return np.array(image.data[:, :, 0], copy=True)

    def render_depth(self, X_WC) -> np.ndarray:
        """Depth image (H, W) float32 metres (inf where nothing is in range)."""
        image = self._query().RenderDepthImage(self._depth_camera, self._world_id, X_WC)
        return np.array(image.data[:, :, 0], copy=True)

    def view_pose(self, azimuth, elevation, radius):
        """Pose of the upright camera on the viewsphere around the object centre."""
        return viewsphere_pose(self.object_center, radius, azimuth, elevation)

    def render_view(self, azimuth, elevation, radius) -> np.ndarray:
        """RGBA image of the viewsphere view at (azimuth, elevation, radius)."""
        return self.render(self.view_pose(azimuth, elevation, radius))
