"""Terms between the recognizer's f_g and the objective (NN-ESC options, not in the paper)."""

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from av_drake._checks import is_integer


class EvidenceTerm(LeafSystem):
    """f_g + weight * log2(max(n, 1)), n the recognizer's local features in the image: the
    success value with the amount of evidence it rests on (``nn_esc_evidence``, not in the
    paper). A view that shows more of the object (less occluded, larger, better lit) scores
    higher even where f_g alone is flat; each doubling of n counts as ``weight``."""

    def __init__(self, weight: float):
        super().__init__()
        self._weight = float(weight)
        self._fg = self.DeclareVectorInputPort("f_g", 1)
        self._n = self.DeclareVectorInputPort("num_features", 1)
        self.DeclareVectorOutputPort("f", 1, self._calc)

    def _calc(self, context, output):
        n = float(self._n.Eval(context)[0])
        output.SetAtIndex(0, float(self._fg.Eval(context)[0]) + self._weight * math.log2(max(n, 1.0)))


class TopScore(LeafSystem):
    """The largest of the latest image's K hyperplane distances (``nn_esc_fg_class="max"``, not
    in the paper): f_g of whichever class the image supports most, so a view that reveals another
    class than the most probable one scores higher before that class becomes the most probable."""

    def __init__(self, num_classes: int):
        super().__init__()
        if not is_integer(num_classes) or num_classes < 1:
            raise ValueError(f"num_classes must be an integer >= 1, got {num_classes!r}")
        self.DeclareVectorInputPort("scores", int(num_classes))
        self.DeclareVectorOutputPort("f_g", 1, self._calc)

    def _calc(self, context, output):
        output.SetAtIndex(0, float(np.max(self.get_input_port().Eval(context))))
