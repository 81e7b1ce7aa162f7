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

from __future__ import annotations

from aom_torch.core.optional import lazy_exports

# imported on first use (PEP 562): the numpy CPU path (baselines, cpu_terms, graphcut, osh, mrf on
# the CPU) loads without torch, which only the tensor terms (potentials) need
_WHERE = {"BoxSegmenter": "baselines", "GrabCutSegmenter": "baselines", "LabelSegmenter": "baselines",
          "Segmenter": "baselines", "WholeBoxSegmenter": "baselines", "MRFSegmenter": "mrf",
          "Segmentation": "mrf", "segment_frame": "mrf", "ObjectScaleHistograms": "osh",
          "OSHAccumulator": "osh", "load_osh": "osh", "save_osh": "osh", "MRFPotentials": "potentials",
          "mrf_potentials": "potentials"}

__all__ = sorted(_WHERE)


__getattr__, __dir__ = lazy_exports(__name__, _WHERE, globals())
