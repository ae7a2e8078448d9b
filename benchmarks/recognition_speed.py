"""Speed of the active-recognition loop: wall time per run and real-time factor.

    python benchmarks/recognition_speed.py [--runs 3] [--seconds 30] [--model DIR] [--profile] [--cv-threads 1]

Runs the full closed loop (station, recognizer at 7 Hz, objective, NN-ESC,
viewsphere, differential IK) at 320x240 for ``--seconds`` simulated seconds with
the 95% stop disabled, so every run lasts the whole budget, and prints the wall
time and real-time factor of each run and their median (one process; OpenCV, whose SIFT
otherwise spreads over every core, limited to ``--cv-threads``, 1 by default: the target's
one core; the recognizers already compute with one BLAS thread, ``perception/threads.py``,
as a batch's worker processes run everything).
With ``--profile`` each run is profiled (``cProfile``) and the time in OpenCV's SIFT
``detectAndCompute`` and in the simulator's ``Eval`` calls (rendering, plant, the other
systems) is printed beside the run's wall time.
The wall time of a whole Table I batch is printed by
``av-drake experiments recognition`` itself (last line of its table.md).
"""

import argparse
import cProfile
import math
import pstats
import statistics

import cv2

from av_drake.perception.bag_of_features import BagOfFeatures
from av_drake.recognition import RecognitionParams, ensure_recognizer, run_recognition
from av_drake.station import Scenario
from av_drake.paths import builtin_object_set
from av_drake.station import load_object_set
from av_drake.station.scenario import CameraParams


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--model", default=None, help="recognizer folder (default: the cached one)")
    parser.add_argument("--profile", action="store_true", help="profile each run: SIFT and Eval time")
    parser.add_argument("--cv-threads", type=int, default=1,
                        help="OpenCV's thread count (default 1: one core, the target's; 0: OpenCV's default)")
    args = parser.parse_args()
    for name in ("runs", "seconds"):
        v = getattr(args, name)
        if not (math.isfinite(v) and v > 0):
            parser.error(f"--{name} must be positive, got {v!r}")
    if args.cv_threads < 0:
        parser.error(f"--cv-threads must be 0 (OpenCV's default) or more, got {args.cv_threads}")
    if args.cv_threads:
        cv2.setNumThreads(args.cv_threads)
    threads = cv2.getNumThreads()
    params = RecognitionParams(duration_sec=args.seconds, stop_probability=1.0)
    model_dir = args.model or ensure_recognizer(builtin_object_set(), CameraParams(), params.radius)
    model = BagOfFeatures.load(model_dir)
    names = load_object_set(builtin_object_set()).names
    rtfs = []
    for k in range(args.runs):
        name = names[k % len(names)]
        scenario = Scenario(object=name, platform_angle_deg=60.0 * k, seed=k)
        prof = cProfile.Profile() if args.profile else None
        if prof:
            prof.enable()
        s = run_recognition(scenario, params, model)
        rtfs.append(s["real_time_factor"])
        print(f"run {k}: {name:<16} {s['sim_time']:.0f} s simulated in {s['wall_time']:5.2f} s wall, "
              f"real-time factor {s['real_time_factor']:.1f}x")
        if prof:
            prof.disable()
            print("        " + _profile_line(pstats.Stats(prof)))
    print(f"median real-time factor over {args.runs} runs: {statistics.median(rtfs):.1f}x "
          f"(320x240, recognizer at {params.loop_hz:g} Hz, motion at {params.motion_hz:g} Hz, "
          f"{threads} OpenCV thread{'s' if threads != 1 else ''})")


def _profile_line(stats: pstats.Stats) -> str:
    """SIFT's and the simulator's Eval's total time (s) and SIFT's calls from a run's profile."""
    sift = evals = 0.0
    calls = 0
    for (_, _, func), (_, ncalls, tottime, _, _) in stats.stats.items():
        if "detectAndCompute" in func:
            sift += tottime
            calls += ncalls
        elif func.endswith(".Eval}") or "framework.Eval" in func:
            evals += tottime
    per = 1000.0 * sift / calls if calls else float("nan")
    return f"profile: SIFT detectAndCompute {sift:.2f} s ({calls} frames, {per:.1f} ms each), simulator Eval {evals:.2f} s"


if __name__ == "__main__":
    main()
