"""Speed of the active-recognition loop: wall time per run and real-time factor.

    python benchmarks/recognition_speed.py [--runs 3] [--seconds 30] [--model DIR]

Runs the full closed loop (station, recognizer at 7 Hz, objective, NN-ESC,
viewsphere, differential IK) at 320x240 for ``--seconds`` simulated seconds with
the 95% stop disabled, so every run lasts the whole budget, and prints the wall
time and real-time factor of each run and their median (one process, one core).
The wall time of a whole Table I batch is printed by
``av-drake experiments recognition`` itself (last line of its table.md).
"""

import argparse
import statistics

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
    args = parser.parse_args()
    params = RecognitionParams(duration_sec=args.seconds, stop_probability=1.0)
    model_dir = args.model or ensure_recognizer(builtin_object_set(), CameraParams(), params.radius)
    model = BagOfFeatures.load(model_dir)
    names = load_object_set(builtin_object_set()).names
    rtfs = []
    for k in range(args.runs):
        name = names[k % len(names)]
        s = run_recognition(Scenario(object=name, platform_angle_deg=60.0 * k, seed=k), params, model)
        rtfs.append(s["real_time_factor"])
        print(f"run {k}: {name:<16} {s['sim_time']:.0f} s simulated in {s['wall_time']:5.2f} s wall, "
              f"real-time factor {s['real_time_factor']:.1f}x")
    print(f"median real-time factor over {args.runs} runs: {statistics.median(rtfs):.1f}x "
          f"(320x240, recognizer at {params.loop_hz:g} Hz, motion at {params.motion_hz:g} Hz)")


if __name__ == "__main__":
    main()
