"""Image -> success value: bag-of-features and Gabor-jet recognizers, EFD silhouette grasps, and the
EM segmenter of the learning method with its background and hand models."""

from av_drake.perception.background_model import BackgroundModel, BackgroundParams, learn_background
from av_drake.perception.bag_of_features import BagOfFeatures, BagOfFeaturesParams
from av_drake.perception.efd_grasp import EfdGraspParams, Grasp, synthesize_grasp
from av_drake.perception.efd_grasp_system import EfdGraspScorer, EfdGraspScorerParams
from av_drake.perception.em_segmenter import EmParams, EmSegmenter, segment
from av_drake.perception.gabor_recognizer import DepthObjectRegion, GaborJetClassifier, GaborJetRecognizer
from av_drake.perception.hand_model import HandColourModel, HandModelParams, learn_hand_model
from av_drake.perception.recognizer import Recognizer, RecognizerParams

__all__ = ["BackgroundModel", "BackgroundParams", "BagOfFeatures", "BagOfFeaturesParams", "DepthObjectRegion",
           "EfdGraspParams", "EfdGraspScorer", "EfdGraspScorerParams", "EmParams", "EmSegmenter",
           "GaborJetClassifier", "GaborJetRecognizer", "Grasp", "HandColourModel", "HandModelParams", "Recognizer",
           "RecognizerParams", "learn_background", "learn_hand_model", "segment", "synthesize_grasp"]
