"""One scan of a held object by the iiwa before a fixed camera (Ude et al. 2008, Sec. 2).

    python examples/scanning_diagram.py --out DIR [--strategy 1|2|3] [--object NAME]
        [--objects FILE] [--seed N] [--feature label|projected] [--max-duration S]
        [--meshcat] [--html FILE]

hand-eye calibration (marker + OpenCV PnP) -> label image -> object centre and size ->
ImageJacobianServo (eqs. 1-5, 8, estimated camera) + ManipulabilityNullSpace (eqs. 6-7)
+ ScanSupervisor (reversals at joint limits / singularities) -> iiwa.  Writes
hand_eye.json, summary.json, directions.csv, trajectory.csv, view_directions.png,
camera_<t>s.png images and diagram.dot (+ .svg when graphviz is installed) into --out.
"""

import argparse
import sys

from av_drake.experiment_common import command_errors
from av_drake.object_learning.cli import add_scan_run_arguments, scan_run_from_args


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_scan_run_arguments(parser)
    args = parser.parse_args(argv)
    with command_errors(parser, argv):  # bad input or Ctrl-C: a message, no traceback
        scan_run_from_args(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
