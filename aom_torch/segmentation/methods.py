"""The MRF variants of Table 2.1 and which terms each uses (no torch: shared by the tensor terms of
:mod:`.potentials` and the numpy terms of :mod:`.cpu_terms`)."""

from __future__ import annotations

from typing import Literal

Method = Literal["hcs", "hc", "hs", "gcs", "hcsn"]
METHODS: tuple[str, ...] = ("hcs", "hc", "hs", "gcs", "hcsn")
#: Which pairwise terms each variant of Table 2.1 uses: (colour, spatial, normal).
METHOD_TERMS: dict[str, tuple[bool, bool, bool]] = {
    "hs": (False, False, False),
    "hc": (True, False, False),
    "hcs": (True, True, False),
    "gcs": (True, True, False),
    "hcsn": (True, True, True),
}
#: sigma of the GCS Gaussian prior as a fraction of the box width / height (§2.3.2).
GAUSSIAN_SIGMA_FRACTION = 1.0 / 3.0
