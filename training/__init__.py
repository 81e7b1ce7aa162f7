"""Training code (not installed with the package): attribute classifiers and codebooks
(chapter 4) and, from the segmentation side, Object Scale Histograms (chapter 2).

Needs the ``train`` extra (``lightning``, ``scikit-learn``)."""
