"""Active grasping of an unknown object by extremum seeking, with physics, in Drake.

    python examples/grasp_diagram.py --out DIR [--scenario FILE] [--object NAME] [--orientation DEG]
        [--initial-pose 0|1] [--initial-views fixed|hard | --initial-view AZ EL]
        [--optimizer nn_esc|passive|random_walk] [--budget S] [--seed N]
        [--objects FILE] [--meshcat] [--html FILE]

depth camera -> EFD grasp scorer -> objective -> NN-ESC -> viewsphere -> grasp executor
-> differential IK -> UR5 with a parallel gripper (discrete plant, point contact).
After one NN-ESC cycle the camera returns to the best view seen, the gripper aligns
with the synthesised grasp, approaches along the camera axis, closes, lifts 10 cm and
holds 2 s.  Writes summary.json, trajectory.csv, quality_velocity.png,
initial/final_silhouette.png (the final one: the decided grasp, of quality final_quality,
on the depth image it was decided on) and diagram.dot into --out.
"""

import argparse
import sys

from av_drake.experiment_common import command_errors
from av_drake.grasping.cli import add_run_arguments, run_from_args


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_run_arguments(parser)
    args = parser.parse_args(argv)
    with command_errors(parser, argv):  # bad input or Ctrl-C: a message, no traceback
        run_from_args(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
