"""Success value -> camera velocity: NN-ESC, the objective value, perturbation ESC, the baselines,
the escape leg, and the image-Jacobian servo of the learning method."""

from av_drake.control.baselines import Passive, RandomWalk, ViewpointSweep
from av_drake.control.escape import EscapeParams, StallEscape
from av_drake.control.image_jacobian_servo import ImageJacobianServo, ImageJacobianServoParams
from av_drake.control.nn_esc import NnEsc, NnEscCore, NnEscParams
from av_drake.control.objective import (
    ObjectiveParams, ObjectiveValue, WorkspaceBound, barrier_for_nn_esc, interval_bounds)
from av_drake.control.perturbation_esc import PerturbationEsc, PerturbationEscCore, PerturbationEscParams

__all__ = ["EscapeParams", "ImageJacobianServo", "ImageJacobianServoParams", "NnEsc", "NnEscCore", "NnEscParams",
           "ObjectiveParams", "ObjectiveValue", "Passive", "PerturbationEsc", "PerturbationEscCore",
           "PerturbationEscParams", "RandomWalk", "StallEscape", "ViewpointSweep", "WorkspaceBound",
           "barrier_for_nn_esc", "interval_bounds"]
