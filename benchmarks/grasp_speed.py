"""Physics speed of the grasp station and of whole grasping runs (real-time factors).

    python benchmarks/grasp_speed.py [--object box] [--seconds 4]

1. The grasp station alone: the arm follows a constant joint-velocity command, the gripper
   closes, no camera image is rendered; for each discrete contact approximation and time step.
2. One baseline grasp run (grasp from the initial view: approach, close, lift, hold) and one
   active run (NN-ESC until one cycle, then the grasp), camera and grasp scorer at 7 Hz.
Prints simulated time, wall time and the real-time factor of each.
"""

import argparse
import time

import numpy as np
from pydrake.systems.analysis import Simulator

from av_drake.grasping import GraspingParams, default_grasp_object_set, run_grasping
from av_drake.station import Scenario
from av_drake.station.grasp_station import GraspStationParams, MakeGraspStation


def station_rtf(scenario, params, seconds):
    station = MakeGraspStation(scenario, params=params)
    context = station.CreateDefaultContext()
    station.set_joint_positions(context, station.home_q)
    station.GetInputPort("ur5.velocity_command").FixValue(context, np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.1]))
    station.GetInputPort("gripper.width_command").FixValue(context, [0.02])
    simulator = Simulator(station, context)
    simulator.AdvanceTo(0.01)
    wall = time.perf_counter()
    simulator.AdvanceTo(seconds)
    return seconds / (time.perf_counter() - wall)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--object", default="box")
    parser.add_argument("--seconds", type=float, default=4.0)
    args = parser.parse_args()
    scenario = Scenario(object_set=str(default_grasp_object_set()), object=args.object)
    print("grasp station, physics only (no rendering):")
    for approximation in ("lagged", "sap"):
        for step in (1e-3, 2e-3):
            rtf = station_rtf(scenario, GraspStationParams(time_step=step, contact_approximation=approximation),
                              args.seconds)
            print(f"  {approximation:7s} time step {step * 1e3:.0f} ms: {rtf:5.2f}x real time")
    step_ms = GraspStationParams().time_step * 1e3
    print(f"whole runs (camera 320x240 and grasp scorer at 7 Hz, physics {step_ms:g} ms lagged):")
    for optimizer in ("passive", "nn_esc"):
        s = run_grasping(scenario, GraspingParams(optimizer=optimizer))
        print(f"  {optimizer:6s}: {s['sim_time']:5.1f} s simulated in {s['wall_time']:5.1f} s "
              f"({s['real_time_factor']:.2f}x), grasped: {s['success']}")


if __name__ == "__main__":
    main()
