"""Active object recognition by extremum seeking, closed in Drake.

    python examples/recognition_diagram.py [--object NAME] [--platform-angle DEG]
        [--occlusion] [--lighting nominal|dim|side] [--optimizer nn_esc|perturbation_esc|...]
        [--seed N] [--objects FILE] [--recognizer bof|gabor] [--model DIR]
        [--meshcat] [--html FILE] [--out DIR]

camera -> recognizer -> objective -> NN-ESC -> viewsphere -> differential IK -> UR5.
``--recognizer bof`` (default) trains (and caches) a bag-of-features recognizer for the
object set on first use; ``--recognizer gabor --model DIR`` uses a saved Gabor-jet
classifier, its object region from the camera's depth image and the viewsphere.  Writes
summary.json, trajectory.csv, plots, first/last images and diagram.dot into --out.
"""

import argparse
import sys

from av_drake.experiment_common import command_errors
from av_drake.recognition.cli import add_run_arguments, run_from_args


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_run_arguments(parser)
    args = parser.parse_args(argv)
    with command_errors(parser, argv):  # bad input or Ctrl-C: a message, no traceback
        run_from_args(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
