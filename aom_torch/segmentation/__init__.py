"""Foreground segmentation inside detection boxes (chapter 2).

- :mod:`.osh`: Object Scale Histograms (training counts, compact files, ``-ln OSH`` tables).
- :mod:`.potentials`: the MRF terms as batched tensor ops (eqs. 2.1-2.6, Lai et al.'s normal
  term), :class:`MRFPotentials` and its ONNX export.
- :mod:`.cpu_terms`: the same terms for one box with numpy, in the form the cut takes (the CPU
  fast path of :class:`MRFSegmenter`).
- :mod:`.graphcut`: the cut with PyMaxflow, built from arrays in one call each.
- :mod:`.mrf`: :class:`MRFSegmenter` (the ``Segmenter`` protocol; every detection of a frame in
  one call) and :class:`Segmentation` results with masks and camera / world points.
- :mod:`.baselines`: whole box, valid-depth box, GrabCut, ground-truth labels.
- :mod:`.overlay`: pictures of masks over the image.
"""

from aom_torch.segmentation.baselines import (BoxSegmenter, GrabCutSegmenter, LabelSegmenter, Segmenter,
                                              WholeBoxSegmenter)
from aom_torch.segmentation.mrf import MRFSegmenter, Segmentation, segment_frame
from aom_torch.segmentation.osh import ObjectScaleHistograms, OSHAccumulator, load_osh, save_osh
from aom_torch.segmentation.potentials import MRFPotentials, mrf_potentials

__all__ = [
    "BoxSegmenter", "GrabCutSegmenter", "LabelSegmenter", "MRFPotentials", "MRFSegmenter",
    "ObjectScaleHistograms", "OSHAccumulator", "Segmentation", "Segmenter", "WholeBoxSegmenter",
    "load_osh", "mrf_potentials", "save_osh", "segment_frame",
]
