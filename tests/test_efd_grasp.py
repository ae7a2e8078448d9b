"""Grasp synthesis on EFD contours (numpy core) and the EfdGraspScorer LeafSystem."""

import dataclasses
import json

import cv2
import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    Box,
    ClippingRange,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    GeometryInstance,
    MakeRenderEngineVtk,
    PerceptionProperties,
    RenderCameraCore,
    RenderEngineVtkParams,
    SceneGraph,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import CameraInfo, ImageDepth32F, RgbdSensor

from av_drake.perception import efd
from av_drake.perception.efd_grasp import (
    EfdGraspParams,
    Grasp,
    GraspStatus,
    force_closure,
    metres_to_pixels,
    synthesize_grasp,
)
from av_drake.perception.efd_grasp_system import (
    EfdGraspScorer,
    EfdGraspScorerParams,
    grasp_in_world,
)
from av_drake.perception.silhouette import outer_contour
from av_drake.spatial import viewsphere_pose

W, H = 320, 240


def blank():
    return np.zeros((H, W), np.uint8)


def dumbbell():
    """Two discs joined by a thin bar: a clear concave neck."""
    m = blank()
    cv2.circle(m, (110, 120), 40, 1, -1)
    cv2.circle(m, (210, 120), 40, 1, -1)
    cv2.rectangle(m, (110, 108), (210, 132), 1, -1)
    return m.astype(bool)


def mug():
    """Side view of a mug: a body with a ring handle."""
    m = blank()
    cv2.rectangle(m, (120, 70), (190, 180), 1, -1)
    cv2.ellipse(m, (190, 125), (30, 35), 0, 0, 360, 1, 12)
    return m.astype(bool)


def convex_hull(mask):
    hull = cv2.convexHull(outer_contour(mask).astype(np.int32))
    m = blank()
    cv2.fillPoly(m, [hull], 1)
    return m.astype(bool)


def disc(r, center=(160, 120)):
    m = blank()
    cv2.circle(m, center, r, 1, -1)
    return m.astype(bool)


# --- force closure on hand-made contact pairs ----------------------------------------------


def test_force_closure_accepts_opposed_contacts():
    # Opposite faces of a box, contact 1 on the left face (normal -x), contact 2 on the right.
    assert force_closure([0, 0], [-1, 0], [10, 0], [1, 0], mu=0.5)
    # Offset along the faces by 3 on a width of 10: line at 16.7 deg < atan(0.5) = 26.6 deg.
    assert force_closure([0, 0], [-1, 0], [10, 3], [1, 0], mu=0.5)


def test_force_closure_rejects_pairs_outside_the_cones():
    # Offset 6 on a width of 10: 31 deg, outside the 26.6 deg cone; inside a mu = 1 cone.
    assert not force_closure([0, 0], [-1, 0], [10, 6], [1, 0], mu=0.5)
    assert force_closure([0, 0], [-1, 0], [10, 6], [1, 0], mu=1.0)
    # Frictionless contacts never give two-finger force closure.
    assert not force_closure([0, 0], [-1, 0], [10, 0], [1, 0], mu=0.0)
    # Normals facing each other (the two inner walls of a slot): the fingers would push apart.
    assert not force_closure([0, 0], [1, 0], [10, 0], [-1, 0], mu=0.5)
    # A normal tilted 40 deg away from the closing line.
    n1 = [-np.cos(np.radians(40)), np.sin(np.radians(40))]
    assert not force_closure([0, 0], n1, [10, 0], [1, 0], mu=0.5)
    assert force_closure([0, 0], n1, [10, 0], [1, 0], mu=1.0)
    # Coincident contacts.
    assert not force_closure([1, 1], [-1, 0], [1, 1], [1, 0], mu=0.5)


def test_force_closure_is_vectorised_and_validates():
    p1 = np.array([[0, 0], [0, 0]])
    p2 = np.array([[10, 0], [10, 6]])
    n1 = np.array([[-1, 0], [-1, 0]])
    n2 = np.array([[1, 0], [1, 0]])
    np.testing.assert_array_equal(force_closure(p1, n1, p2, n2, 0.5), [True, False])
    with pytest.raises(ValueError, match="mu"):
        force_closure([0, 0], [-1, 0], [1, 0], [1, 0], mu=-0.1)
    with pytest.raises(ValueError, match="p2"):
        force_closure([0, 0], [-1, 0], [1, 0, 0], [1, 0], mu=0.1)


# --- grasp quality -------------------------------------------------------------------------


def test_grasp_on_dumbbell_is_at_the_neck():
    g = synthesize_grasp(dumbbell())
    assert g.valid and g.status == GraspStatus.OK
    assert np.all(np.abs(g.points[:, 0] - 160) < 25)  # both contacts on the bar
    assert abs(abs(g.direction[1]) - 1.0) < 0.05  # closing across the bar
    assert np.all(g.curvatures < 0)  # both contacts concave
    assert g.quality == pytest.approx(-g.curvatures.sum())


@pytest.mark.parametrize("normalize", [False, True])  # pixel and dimensionless curvature
@pytest.mark.parametrize("shape", [dumbbell, mug])
def test_concave_handle_scores_higher_than_its_convex_hull(shape, normalize):
    params = EfdGraspParams(normalize_curvature=normalize)
    g_shape = synthesize_grasp(shape(), params)
    g_hull = synthesize_grasp(convex_hull(shape()), params)
    assert g_shape.valid and g_hull.valid
    assert g_shape.quality > 0.0
    assert g_shape.quality > g_hull.quality + 0.5 * g_shape.quality


def test_disc_quality_is_minus_two_over_r():
    g = synthesize_grasp(disc(40), EfdGraspParams(order=6))
    assert g.valid
    assert g.quality == pytest.approx(-2.0 / 40.0, rel=0.1)
    assert g.width_px == pytest.approx(80.0, abs=2.0)  # a diameter
    g_norm = synthesize_grasp(disc(40), EfdGraspParams(order=6, normalize_curvature=True))
    assert g_norm.quality == pytest.approx(-2.0, rel=0.1)


def test_gripper_opening_limits_the_grasp():
    m = blank()
    m[100:140, 100:220] = True  # 120 x 40 px block
    g = synthesize_grasp(m.astype(bool), EfdGraspParams(max_width_px=60.0))
    assert g.valid and g.width_px <= 60.0
    assert g.width_px == pytest.approx(39.0, abs=3.0)  # across the short side
    assert abs(g.direction[1]) > 0.95
    too_small = synthesize_grasp(m.astype(bool), EfdGraspParams(max_width_px=20.0))
    assert not too_small.valid and too_small.status == GraspStatus.NO_FORCE_CLOSURE


def test_frictionless_contacts_give_no_grasp():
    g = synthesize_grasp(dumbbell(), EfdGraspParams(mu=0.0))
    assert not g.valid and g.status == GraspStatus.NO_FORCE_CLOSURE
    assert g.quality == EfdGraspParams().invalid_quality


def _ray_reenters(mask, start, direction, skip=4.0):
    """Whether the ray start + s direction (s > skip px) meets the mask."""
    s = np.arange(skip, 400.0, 0.5)
    p = np.asarray(start) + s[:, None] * np.asarray(direction)
    p = np.round(p).astype(int)
    inside = (p[:, 0] >= 0) & (p[:, 0] < W) & (p[:, 1] >= 0) & (p[:, 1] < H)
    p = p[inside]
    return bool(mask[p[:, 1], p[:, 0]].any())


def test_fingers_must_reach_their_contacts():
    # A thick ring with a slot at the bottom: pairs across the wall with one contact on the
    # inner surface score well, but that finger can only come in through the slot.
    m = blank()
    cv2.circle(m, (160, 120), 60, 1, -1)
    cv2.circle(m, (160, 120), 35, 0, -1)
    cv2.rectangle(m, (150, 150), (170, 200), 0, -1)
    ring = m.astype(bool)
    blind = synthesize_grasp(ring, EfdGraspParams(check_access=False))
    seeing = synthesize_grasp(ring, EfdGraspParams(check_access=True))
    assert blind.valid and seeing.valid

    def blocked(g):
        return _ray_reenters(ring, g.points[0], -g.direction) or _ray_reenters(
            ring, g.points[1], g.direction
        )

    assert blocked(blind)
    assert not blocked(seeing)
    assert seeing.quality <= blind.quality


def test_mask_and_contour_inputs_agree():
    m = mug()
    a = synthesize_grasp(m)
    b = synthesize_grasp(outer_contour(m))
    np.testing.assert_allclose(a.points, b.points)
    assert a.quality == b.quality


def test_overrides_replace_params():
    a = synthesize_grasp(disc(40), EfdGraspParams(max_width_px=50.0))
    b = synthesize_grasp(disc(40), EfdGraspParams(), max_width_px=50.0)
    assert not a.valid and not b.valid


# --- defined outputs on degenerate silhouettes ---------------------------------------------


def _tiny():
    m = blank()
    m[100:103, 100:103] = 1
    return m.astype(bool)


def _on_border():
    m = blank()
    m[:50, 100:180] = 1
    return m.astype(bool)


@pytest.mark.parametrize(
    "mask, status",
    [
        (blank().astype(bool), GraspStatus.EMPTY),
        (_on_border(), GraspStatus.TOUCHES_BORDER),
        (_tiny(), GraspStatus.TOO_FEW_POINTS),
    ],
)
def test_degenerate_masks_give_invalid_grasps(mask, status):
    g = synthesize_grasp(mask, EfdGraspParams(invalid_quality=-3.0))
    assert not g.valid and g.status == status
    assert g.quality == -3.0
    assert np.all(np.isfinite(g.points)) and np.all(g.direction == 0)


def test_border_check_can_be_disabled():
    g = synthesize_grasp(_on_border(), EfdGraspParams(reject_border=False))
    assert g.valid


def test_collinear_contour_is_degenerate():
    line = np.column_stack([np.arange(30.0), np.arange(30.0)])
    g = synthesize_grasp(line)
    assert not g.valid and g.status == GraspStatus.DEGENERATE


def test_grasp_is_immutable_and_finite():
    g = synthesize_grasp(dumbbell())
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.quality = 1.0
    with pytest.raises(ValueError):
        g.points[0, 0] = 1.0
    with pytest.raises(ValueError, match="quality"):
        Grasp(quality=np.nan)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(order=0), "order"),
        (dict(mu=-1.0), "mu"),
        (dict(n_samples=4), "n_samples"),
        (dict(max_width_px=1.0), "max_width_px"),
        (dict(min_contour_points=2), "min_contour_points"),
        (dict(invalid_quality=np.inf), "invalid_quality"),
        (dict(infeasibility_weight=-1.0), "infeasibility_weight"),
        (dict(infeasibility_weight=np.nan), "infeasibility_weight"),
    ],
)
def test_bad_params_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        EfdGraspParams(**kwargs)


def test_bad_sources_raise():
    with pytest.raises(ValueError, match="source"):
        synthesize_grasp(np.zeros(10))
    with pytest.raises(ValueError, match="finite"):
        synthesize_grasp(np.array([[0.0, 0.0], [1.0, np.nan], [2.0, 0.0]]))


def test_metres_to_pixels():
    assert metres_to_pixels(0.1, 0.5, 300.0) == pytest.approx(60.0)
    with pytest.raises(ValueError, match="depth_m"):
        metres_to_pixels(0.1, 0.0, 300.0)


def test_grasp_points_lie_on_the_efd_contour():
    g = synthesize_grasp(mug())
    coeffs, locus = efd.efd_coefficients(outer_contour(mug()), EfdGraspParams().order)
    np.testing.assert_allclose(efd.reconstruct(coeffs, locus, g.t), g.points, atol=1e-9)


# --- the LeafSystem ------------------------------------------------------------------------

INFO = CameraInfo(W, H, np.pi / 4)
# Camera 0.5 m above the table looking straight down (+z_C = -z_W).
X_WC = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.5, 0.0, 0.5])


def depth_image(mask, height=0.1):
    """ImageDepth32F of the table seen from X_WC with ``mask`` pixels ``height`` m tall."""
    img = ImageDepth32F(W, H)
    d = np.full((H, W), 0.5, np.float32)
    d[mask] = 0.5 - height
    img.mutable_data[:, :, 0] = d
    return img


def make_dut(**kwargs):
    dut = EfdGraspScorer(camera_info=INFO, params=EfdGraspScorerParams(**kwargs))
    context = dut.CreateDefaultContext()
    dut.GetInputPort("X_WC").FixValue(context, X_WC)
    return dut, context


def outputs(dut, context):
    return (
        dut.GetOutputPort("f_g").Eval(context)[0],
        dut.GetOutputPort("valid").Eval(context)[0],
        dut.GetOutputPort("grasp").Eval(context),
    )


def test_system_scores_a_normal_frame():
    dut, context = make_dut()
    dut.GetInputPort("depth_image").FixValue(context, depth_image(dumbbell()))
    f_g, valid, _ = outputs(dut, context)
    assert valid == 0.0 and f_g == EfdGraspParams().invalid_quality  # not computed yet
    Simulator(dut, context).AdvanceTo(0.0)
    f_g, valid, grasp = outputs(dut, context)
    expected = synthesize_grasp(dumbbell())
    assert valid == 1.0 and grasp.valid
    assert f_g == pytest.approx(expected.quality)
    np.testing.assert_allclose(grasp.points, expected.points)


@pytest.mark.parametrize(
    "mask, status",
    [
        (blank().astype(bool), GraspStatus.EMPTY),
        (_on_border(), GraspStatus.TOUCHES_BORDER),
        (_tiny(), GraspStatus.TOO_FEW_POINTS),
    ],
)
def test_system_edge_cases_have_defined_outputs(mask, status):
    dut, context = make_dut(grasp=EfdGraspParams(invalid_quality=-2.5))
    dut.GetInputPort("depth_image").FixValue(context, depth_image(mask))
    Simulator(dut, context).AdvanceTo(0.0)
    f_g, valid, grasp = outputs(dut, context)
    assert valid == 0.0 and f_g == -2.5 and np.isfinite(f_g)
    assert grasp.status == status


def test_system_refuses_a_depth_image_of_another_size():
    dut, context = make_dut()
    dut.GetInputPort("depth_image").FixValue(context, ImageDepth32F(2 * W, 2 * H))
    with pytest.raises(ValueError, match=f"depth_image is {2 * W} x {2 * H} px, but the scorer was built for a "
                                         f"{W} x {H} camera"):
        Simulator(dut, context).AdvanceTo(0.0)


def test_system_with_no_depth_return_is_empty():
    dut, context = make_dut()
    img = ImageDepth32F(W, H)
    img.mutable_data[:] = np.inf
    dut.GetInputPort("depth_image").FixValue(context, img)
    Simulator(dut, context).AdvanceTo(0.0)
    f_g, valid, grasp = outputs(dut, context)
    assert valid == 0.0 and np.isfinite(f_g) and grasp.status == GraspStatus.EMPTY


def test_system_updates_at_its_rate():
    dut, context = make_dut(rate_hz=7.0)
    port = dut.GetInputPort("depth_image")
    port.FixValue(context, depth_image(dumbbell()))
    sim = Simulator(dut, context)
    sim.AdvanceTo(0.0)
    assert outputs(dut, context)[1] == 1.0
    port.FixValue(context, depth_image(blank().astype(bool)))
    sim.AdvanceTo(0.9 / 7.0)
    assert outputs(dut, context)[1] == 1.0  # still the t = 0 result
    sim.AdvanceTo(1.1 / 7.0)
    assert outputs(dut, context)[1] == 0.0


def test_system_gripper_opening_in_metres():
    # The dumbbell neck is 25 px tall at 0.4 m depth; f = 289.7 px, so 25 px ~ 3.5 cm.
    wide, ctx_wide = make_dut(max_opening_m=0.06)
    narrow, ctx_narrow = make_dut(max_opening_m=0.02)
    for dut, context in ((wide, ctx_wide), (narrow, ctx_narrow)):
        dut.GetInputPort("depth_image").FixValue(context, depth_image(dumbbell()))
        Simulator(dut, context).AdvanceTo(0.0)
    assert outputs(wide, ctx_wide)[1] == 1.0
    assert outputs(wide, ctx_wide)[2].width_px <= metres_to_pixels(0.06, 0.4, INFO.focal_x())
    assert outputs(narrow, ctx_narrow)[1] == 0.0


def test_system_params_validate():
    with pytest.raises(ValueError, match="rate_hz"):
        EfdGraspScorerParams(rate_hz=0.0)
    with pytest.raises(ValueError, match="max_opening_m"):
        EfdGraspScorerParams(max_opening_m=-0.1)
    with pytest.raises(ValueError, match="grasp must be"):
        EfdGraspScorerParams(grasp=dict(order=3))
    with pytest.raises(ValueError, match="camera_info"):
        EfdGraspScorer(camera_info=(320, 240))
    with pytest.raises(ValueError, match="intrinsics"):
        EfdGraspScorer(camera_info=(320, 240, -1.0))


def test_system_accepts_width_height_fov():
    dut = EfdGraspScorer(camera_info=(W, H, np.pi / 4))
    context = dut.CreateDefaultContext()
    dut.GetInputPort("X_WC").FixValue(context, X_WC)
    dut.GetInputPort("depth_image").FixValue(context, depth_image(mug()))
    Simulator(dut, context).AdvanceTo(0.0)
    assert outputs(dut, context)[1] == 1.0


def test_system_in_a_diagram_with_a_rendered_depth_camera():
    # RgbdSensor (VTK) -> EfdGraspScorer; an 8 cm wide box on the table seen from 0.4 m.
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
    source = scene_graph.RegisterSource("test")
    for shape, X in (
        (Box(2.0, 2.0, 0.02), RigidTransform([0.5, 0.0, -0.01])),
        (Box(0.08, 0.08, 0.12), RigidTransform([0.5, 0.0, 0.06])),
    ):
        gid = scene_graph.RegisterAnchoredGeometry(source, GeometryInstance(X, shape, str(X)))
        scene_graph.AssignRole(source, gid, PerceptionProperties())
    core = RenderCameraCore("vtk", INFO, ClippingRange(0.01, 10.0), RigidTransform())
    camera = builder.AddSystem(
        RgbdSensor(
            parent_id=scene_graph.world_frame_id(),
            X_PB=viewsphere_pose([0.5, 0.0, 0.06], 0.4, np.pi, np.radians(30)),
            color_camera=ColorRenderCamera(core, False),
            depth_camera=DepthRenderCamera(core, DepthRange(0.02, 5.0)),
        )
    )
    builder.Connect(scene_graph.get_query_output_port(), camera.query_object_input_port())
    dut = builder.AddSystem(
        EfdGraspScorer(camera_info=INFO, params=EfdGraspScorerParams(max_opening_m=0.1))
    )
    builder.Connect(camera.depth_image_32F_output_port(), dut.GetInputPort("depth_image"))
    builder.Connect(camera.body_pose_in_world_output_port(), dut.GetInputPort("X_WC"))
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.0)
    f_g, valid, grasp = outputs(dut, dut.GetMyContextFromRoot(simulator.get_context()))
    assert valid == 1.0 and np.isfinite(f_g)
    # The box's front face is centred in the image; the grasp closes across its 8 cm width
    # (8 cm at ~0.4 m is ~58 px with f = 289.7 px).
    assert abs(grasp.direction[0]) > 0.98
    assert grasp.width_px == pytest.approx(0.08 * INFO.focal_x() / 0.4, rel=0.1)
    assert np.all(np.abs(grasp.points[:, 0] - (W - 1) / 2) < 40)


def test_grasp_copies_stay_read_only_and_serialise():
    g = synthesize_grasp(dumbbell())
    clone = AbstractValue.Make(g).Clone().get_value()
    assert not clone.points.flags.writeable
    np.testing.assert_array_equal(clone.points, g.points)
    d = json.loads(json.dumps(g.to_dict()))
    assert d["valid"] is True and d["status"] == "ok"
    np.testing.assert_allclose(d["points"], g.points)
    assert d["quality"] == g.quality


def test_grasp_in_world_back_projects_the_contacts():
    mask = dumbbell()
    img = depth_image(mask)
    grasp = synthesize_grasp(mask)
    p_W, closing_W = grasp_in_world(grasp, img.data, INFO, X_WC)
    # Looking straight down from z = 0.5 onto a 0.1 m tall object: both contacts at z = 0.1,
    # 0.4 m from the camera; pixel offsets from the principal point scale by 0.4 / f.
    np.testing.assert_allclose(p_W[:, 2], 0.1, atol=1e-6)
    K = INFO.intrinsic_matrix()
    inset = grasp.points + np.array([1.0, -1.0])[:, None] * 3.0 * grasp.direction
    x_C = (inset[:, 0] - K[0, 2]) * 0.4 / K[0, 0]
    y_C = (inset[:, 1] - K[1, 2]) * 0.4 / K[1, 1]
    # X_WC is a rotation by pi about x: x_W = 0.5 + x_C, y_W = -y_C.
    np.testing.assert_allclose(p_W[:, 0], 0.5 + x_C, atol=1e-6)
    np.testing.assert_allclose(p_W[:, 1], -y_C, atol=1e-6)
    expected_W = [grasp.direction[0], -grasp.direction[1], 0.0]
    np.testing.assert_allclose(closing_W, expected_W, atol=1e-12)
    with pytest.raises(ValueError, match="valid grasp"):
        grasp_in_world(synthesize_grasp(blank().astype(bool)), img.data, INFO, X_WC)


# --- quality terms, minimum opening and approach clearance --------------------------------


def test_quality_terms_margin_offset_and_cap():
    """The terms of a disc's grasp; the weights combine them; the cap bounds the concavity."""
    g = synthesize_grasp(disc(40), EfdGraspParams(normalize_curvature=True))
    concavity, margin, offset = g.terms
    assert -2.3 < concavity < -1.5 and g.quality == pytest.approx(concavity)  # -2 for an ideal disc
    assert 0.0 < margin <= 1.0 and offset >= 0.0
    # A large margin weight picks an antipodal pair: margin 1, through the centre.
    w = synthesize_grasp(disc(40), EfdGraspParams(normalize_curvature=True, margin_weight=10.0, offset_weight=1.0))
    c, m, e = w.terms
    assert m > 0.99 and e < 0.05
    assert w.quality == pytest.approx(c + 10.0 * m - 1.0 * e)
    neck = synthesize_grasp(dumbbell(), EfdGraspParams(normalize_curvature=True))
    capped = synthesize_grasp(dumbbell(), EfdGraspParams(normalize_curvature=True, max_concavity=0.5))
    assert neck.quality > 0.5 and capped.quality == pytest.approx(0.5)


def test_offset_penalty_moves_the_grasp_to_the_centroid():
    """A disc with a thin tail and a knob: the concave root of the tail wins on concavity;
    with the cap and the offset penalty the chosen closing line passes nearer the centroid."""
    m = blank()
    cv2.circle(m, (120, 120), 50, 1, -1)
    cv2.rectangle(m, (160, 112), (260, 128), 1, -1)
    cv2.circle(m, (262, 120), 18, 1, -1)
    m = m.astype(bool)
    plain = synthesize_grasp(m, EfdGraspParams(normalize_curvature=True))
    weighted = synthesize_grasp(m, EfdGraspParams(normalize_curvature=True, max_concavity=1.0, offset_weight=5.0))
    assert plain.valid and weighted.valid
    assert np.all(plain.points[:, 0] > 160)  # at the tail
    assert weighted.terms[2] < plain.terms[2]


def test_pair_filter_removes_pairs_and_reports_no_clearance():
    everything = synthesize_grasp(dumbbell(), pair_filter=lambda p, n, i, j: np.zeros(len(i), bool))
    assert not everything.valid and everything.status == GraspStatus.NO_CLEARANCE
    # Only pairs on the right disc (u > 170) are allowed: the neck is never chosen.
    right = synthesize_grasp(dumbbell(), pair_filter=lambda p, n, i, j: (p[i, 0] > 170) & (p[j, 0] > 170))
    assert right.valid and np.all(right.points[:, 0] > 170)
    with pytest.raises(ValueError, match="pair_filter"):
        synthesize_grasp(dumbbell(), pair_filter=lambda p, n, i, j: np.ones(3, bool))


def test_finger_clearance_lowest_tip():
    from av_drake.perception.efd_grasp_system import FingerClearance

    f = FingerClearance(clearance=0.0, reach=0.02, half_width=0.011, thickness=0.01, pregrasp_margin=0.03,
                        max_opening=0.116)
    down = np.array([0.0, 0.0, -1.0])
    # Approach straight down, closing horizontal: the tips are `reach` below the centre.
    assert f.lowest_tip_z([[0, 0, 0.1]], [[1, 0, 0]], down, [0.04])[0] == pytest.approx(0.08)
    # Closing along z (vertical): half the opening plus the thickness lower still.
    side = np.array([1.0, 0.0, 0.0])
    low = f.lowest_tip_z([[0, 0, 0.1]], [[0, 0, 1]], side, [0.04])[0]
    assert low == pytest.approx(0.1 - (0.5 * 0.07 + 0.01))
    assert f.opening(0.2) == pytest.approx(0.116)
    with pytest.raises(ValueError, match="reach"):
        FingerClearance(reach=-1.0)


def test_scorer_never_chooses_a_grasp_below_the_support_plane():
    """A camera looking down at a low box: every grasp would put the finger tips below the
    plane, so with the clearance check none is chosen (without it one is)."""
    from av_drake.perception.efd_grasp_system import FingerClearance, score_depth_image
    from av_drake.perception.silhouette import SilhouetteParams

    info = CameraInfo(W, H, np.pi / 4)
    X_WC = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.0, 0.0, 0.5])
    depth = np.full((H, W), 0.5, np.float32)  # the support plane z = 0
    depth[100:140, 130:190] = 0.49  # a box 1 cm tall
    sil = SilhouetteParams(table_height=0.0, margin=0.005)
    free = score_depth_image(depth, info, X_WC, EfdGraspScorerParams(silhouette=sil))
    checked = score_depth_image(depth, info, X_WC, EfdGraspScorerParams(
        silhouette=sil, fingers=FingerClearance(clearance=0.005, max_backoff=0.0)))
    assert free.valid
    assert not checked.valid and checked.status == GraspStatus.NO_CLEARANCE
    tall = depth.copy()
    tall[100:140, 130:190] = 0.42  # 8 cm tall: the tips stay above the plane
    assert score_depth_image(tall, info, X_WC, EfdGraspScorerParams(
        silhouette=sil, fingers=FingerClearance(clearance=0.005, max_backoff=0.0))).valid
    # Backing off 2.5 cm would clear the plane; allowed up to 3 cm it is chosen.
    assert score_depth_image(depth, info, X_WC, EfdGraspScorerParams(
        silhouette=sil, fingers=FingerClearance(clearance=0.005, max_backoff=0.03))).valid


def test_min_opening_in_metres_rejects_thin_parts():
    from av_drake.perception.efd_grasp_system import score_depth_image
    from av_drake.perception.silhouette import SilhouetteParams

    info = CameraInfo(W, H, np.pi / 4)
    X_WC = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.0, 0.0, 0.5])
    depth = np.full((H, W), 0.5, np.float32)
    depth[60:180, 155:165] = 0.4  # a bar 10 px (about 1.2 cm at 0.4 m) wide, 120 px long
    sil = SilhouetteParams(table_height=0.0)
    assert score_depth_image(depth, info, X_WC, EfdGraspScorerParams(silhouette=sil)).width_px < 15
    wide = score_depth_image(depth, info, X_WC, EfdGraspScorerParams(silhouette=sil, min_opening_m=0.03,
                                                                     max_opening_m=0.2))
    assert not wide.valid or wide.width_px * 0.4 / (0.5 * H / np.tan(np.pi / 8)) >= 0.03 - 1e-3
    with pytest.raises(ValueError, match="min_opening_m"):
        EfdGraspScorerParams(min_opening_m=0.2, max_opening_m=0.1)


def _waisted_depth(neck_rows: int):
    """Depth (camera 0.5 m above the support plane, looking down) of a block with a waist: a
    head 60 px wide over a neck 30 px wide and ``neck_rows`` tall over a body 60 px wide, the
    top 10 cm above the plane (a spray bottle's profile, squared off)."""
    d = np.full((H, W), 0.5, np.float32)
    d[50:90, 130:190] = 0.4
    d[90:90 + neck_rows, 145:175] = 0.4
    d[90 + neck_rows:160 + neck_rows, 130:190] = 0.4
    return d


def test_flat_pads_never_grasp_a_notch_narrower_than_the_pad():
    """The neck of a waisted block is a concave, force-closure pair the point-contact quality
    prefers; a flat pad (2.2 cm wide, 16 px at this depth) closing on a 10 px neck touches the
    head and body flanks instead, so with the pad check that pair is rejected and the grasp
    goes across the head or the body; a neck taller than the pad keeps its grasp."""
    from av_drake.perception.efd_grasp_system import FingerClearance, score_depth_image
    from av_drake.perception.silhouette import SilhouetteParams

    info = CameraInfo(W, H, np.pi / 4)
    X_WC = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.0, 0.0, 0.5])

    def grasp(neck_rows, pad_tolerance):
        fingers = FingerClearance(clearance=0.0, max_backoff=0.0, pad_tolerance=pad_tolerance)
        return score_depth_image(_waisted_depth(neck_rows), info, X_WC, EfdGraspScorerParams(
            silhouette=SilhouetteParams(table_height=0.0, margin=0.005), fingers=fingers))

    def on_neck(g, neck_rows):
        return bool(np.all((g.points[:, 1] > 90) & (g.points[:, 1] < 90 + neck_rows)
                           & (g.points[:, 0] > 140) & (g.points[:, 0] < 180)))

    point_fingers = grasp(10, None)
    assert point_fingers.valid and on_neck(point_fingers, 10)
    pads = grasp(10, 0.003)
    assert pads.valid and not on_neck(pads, 10)
    assert np.ptp(pads.points[:, 0]) > 50  # across the head or the body, 60 px wide
    tall = grasp(60, 0.003)
    assert tall.valid and on_neck(tall, 60)
    with pytest.raises(ValueError, match="pad_tolerance"):
        FingerClearance(pad_tolerance=-0.001)


def test_pad_check_keeps_every_pair_across_a_convex_block():
    """On a rectangle's straight sides (and at its corners) nothing stands out beyond a
    contact's tangent line: the pad check rejects no pair the rest of the filter keeps."""
    from av_drake.perception.efd_grasp_system import FingerClearance, clearance_filter

    info = CameraInfo(W, H, np.pi / 4)
    X_WC = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.0, 0.0, 0.5])
    depth = np.full((H, W), np.inf, np.float32)
    depth[100:140, 130:190] = 0.4
    mask = np.isfinite(depth)
    ys = np.linspace(102, 138, 10)
    points = np.concatenate([np.column_stack([np.full(10, 130.0), ys]), np.column_stack([np.full(10, 189.0), ys]),
                             np.column_stack([np.linspace(132, 187, 10), np.full(10, 100.0)])])
    normals = np.concatenate([np.tile([-1.0, 0.0], (10, 1)), np.tile([1.0, 0.0], (10, 1)),
                              np.tile([0.0, -1.0], (10, 1))])
    i, j = np.arange(10), np.arange(10, 20)
    with_pads = clearance_filter(depth, info, X_WC, 0.0, FingerClearance(clearance=0.0, max_backoff=0.0), mask=mask)
    without = clearance_filter(depth, info, X_WC, 0.0, FingerClearance(clearance=0.0, max_backoff=0.0,
                                                                       pad_tolerance=None), mask=mask)
    assert without(points, normals, i, j).all()
    assert with_pads(points, normals, i, j).all()
    assert np.all(with_pads.shortfall(points, normals, i, j) == 0.0)


def test_clearance_filter_rejects_pairs_that_cannot_be_lifted_to_the_world():
    """Contacts moved inwards along the closing line, as grasp_in_world moves them: a pair
    whose moved contacts leave the silhouette (or have no depth) is rejected."""
    from av_drake.perception.efd_grasp_system import FingerClearance, clearance_filter

    info = CameraInfo(W, H, np.pi / 4)
    X_WC = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.0, 0.0, 0.5])
    depth = np.full((H, W), np.inf, np.float32)
    depth[100:140, 130:190] = 0.4
    mask = np.isfinite(depth)
    keep = clearance_filter(depth, info, X_WC, 0.0, FingerClearance(clearance=0.0, max_backoff=0.0), mask=mask)
    points = np.array([[130.0, 120.0], [189.0, 120.0], [125.0, 120.0], [120.0, 120.0]])
    normals = np.zeros_like(points)
    # (0, 1) across the box; (2, 3): both outside, their inset points too.
    assert keep(points, normals, np.array([0, 2]), np.array([1, 3])).tolist() == [True, False]
    no_mask = clearance_filter(depth, info, X_WC, 0.0, FingerClearance(clearance=0.0, max_backoff=0.0))
    assert no_mask(points, normals, np.array([0, 2]), np.array([1, 3])).tolist() == [True, False]  # no depth


# --- the graded invalid quality (a slope out of infeasible views) -------------------------


def test_graded_invalid_quality_falls_with_the_excess_width():
    """Blocks too wide for the opening: the wider, the lower the quality, all at or below the
    invalid quality (so below every valid grasp); without the weight, one plateau."""
    p = EfdGraspParams(max_width_px=30.0, invalid_quality=-10.0, infeasibility_weight=10.0)
    qualities = []
    for h in (36, 42, 48):
        m = blank()
        m[120 - h // 2:120 + h // 2, 100:220] = True  # 120 x h px block, too wide across
        g = synthesize_grasp(m.astype(bool), p)
        assert not g.valid and g.status == GraspStatus.NO_FORCE_CLOSURE
        qualities.append(g.quality)
        # Expected: -10 - 10 * (h - 1 - 30) / 30 (the contour runs on pixel centres).
        assert g.quality == pytest.approx(-10.0 - 10.0 * (h - 1 - 30.0) / 30.0, abs=1.0)
        flat = synthesize_grasp(m.astype(bool), dataclasses.replace(p, infeasibility_weight=0.0))
        assert flat.quality == -10.0
    assert qualities[0] > qualities[1] > qualities[2]
    fits = synthesize_grasp(disc(12), p)
    assert fits.valid and fits.quality > -10.0 > qualities[0]


def test_graded_invalid_quality_of_empty_frames_is_the_floor():
    p = EfdGraspParams(invalid_quality=-10.0, infeasibility_weight=10.0)
    assert synthesize_grasp(blank().astype(bool), p).quality == -20.0
    edge = blank()
    edge[0:40, 0:40] = 1
    g = synthesize_grasp(edge.astype(bool), p)
    assert g.status == GraspStatus.TOUCHES_BORDER and g.quality == -20.0


def test_graded_invalid_quality_uses_the_filters_shortfall():
    """A pair filter that rejects everything: with a ``shortfall`` attribute the quality
    follows the smallest shortfall (clipped to [0, 1]); without one it is the floor."""
    p = EfdGraspParams(invalid_quality=-10.0, infeasibility_weight=10.0)

    def reject(points, normals, i, j):
        return np.zeros(len(i), bool)

    assert synthesize_grasp(dumbbell(), p, pair_filter=reject).quality == -20.0
    for s, expected in ((0.25, -12.5), (0.6, -16.0), (3.0, -20.0)):
        def reject_by(points, normals, i, j, s=s):
            return np.zeros(len(i), bool)
        reject_by.shortfall = lambda points, normals, i, j, s=s: np.full(len(i), s) + 0.1 * (i % 2)
        g = synthesize_grasp(dumbbell(), p, pair_filter=reject_by)
        assert g.status == GraspStatus.NO_CLEARANCE and g.quality == pytest.approx(expected)


def test_clearance_shortfall_shrinks_as_the_object_grows_taller():
    """A camera looking down on a box on the support plane: the taller the box, the nearer
    its grasps come to clearing the plane (smaller shortfall, higher graded quality)."""
    from av_drake.perception.efd_grasp_system import FingerClearance, score_depth_image
    from av_drake.perception.silhouette import SilhouetteParams

    info = CameraInfo(W, H, np.pi / 4)
    X_WC = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.0, 0.0, 0.5])
    sil = SilhouetteParams(table_height=0.0, margin=0.005)
    grasp = EfdGraspParams(invalid_quality=-10.0, infeasibility_weight=10.0)
    fingers = FingerClearance(clearance=0.005, max_backoff=0.0, shortfall_scale=0.03)
    qualities = []
    for height in (0.008, 0.012, 0.016):
        depth = np.full((H, W), 0.5, np.float32)
        depth[100:140, 130:190] = 0.5 - height
        g = score_depth_image(depth, info, X_WC, EfdGraspScorerParams(silhouette=sil, grasp=grasp, fingers=fingers))
        assert not g.valid and g.status == GraspStatus.NO_CLEARANCE
        # Tips 2 cm below the contacts (at the box's top): they miss 0.005 + 0.02 - height.
        assert g.quality == pytest.approx(-10.0 - 10.0 * (0.025 - height) / 0.03, abs=0.3)
        qualities.append(g.quality)
    assert qualities[0] < qualities[1] < qualities[2] < -10.0
    with pytest.raises(ValueError, match="shortfall_scale"):
        FingerClearance(shortfall_scale=0.0)
