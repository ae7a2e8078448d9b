"""Active object recognition by extremum seeking (Calli et al. 2018, Table I).

``loop`` builds the diagram (recognizer, supervisor, ESC search), ``run`` simulates one run
and writes its folder, ``protocol`` is the Table I grid and table, ``cli`` the command
lines; ``model_cache`` and ``training`` train and cache the bag-of-features recognizer;
``recognizers`` picks the recognizer by name (``bof`` or ``gabor``) and ``gabor_training``
trains a Gabor-jet classifier on rendered views.
"""

from av_drake.recognition.loop import (
    OPTIMIZERS, TRAJECTORY_COLUMNS, RecognitionLoop, RecognitionParams, RecognitionSupervisor, RunSignals,
    build_recognition_loop, make_optimizer, restart_signal, supervisor_initial_state, supervisor_update)
from av_drake.recognition.model_cache import (
    TrainingOptions, TrainingSize, ensure_recognizer, load_model, recognizer_dir)
from av_drake.recognition.protocol import (
    METHODS, PLATFORM_ANGLES, protocol_jobs, protocol_table, recognition_job, recognition_job_from_dict,
    run_protocol, write_report)
from av_drake.recognition.recognizers import (
    RECOGNIZERS, add_recognizer, check_model_dir, load_recognizer_model, viewsphere_object_region)
from av_drake.recognition.run import run_recognition, simulate_recognition

__all__ = [
    "METHODS", "OPTIMIZERS", "PLATFORM_ANGLES", "RECOGNIZERS", "add_recognizer", "check_model_dir",
    "load_recognizer_model", "viewsphere_object_region", "TRAJECTORY_COLUMNS", "RecognitionLoop", "RecognitionParams",
    "RecognitionSupervisor", "RunSignals", "TrainingOptions", "TrainingSize", "build_recognition_loop", "ensure_recognizer",
    "load_model", "make_optimizer", "protocol_jobs", "protocol_table", "recognition_job",
    "recognition_job_from_dict", "recognizer_dir", "restart_signal", "run_protocol", "run_recognition",
    "simulate_recognition", "supervisor_initial_state", "supervisor_update", "write_report",
]
