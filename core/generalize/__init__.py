"""Li–Openshaw generalization that never makes contours cross (SPEC §12, §17): curves
(:mod:`.curves`), the two walks (:mod:`.walks`), the region test (:mod:`.regions`), a level
(:mod:`.level`) and the run (:mod:`.run`)."""
from .level import generalize_levels
from .params import GeneralizeParams, GeneralizeReport
from .run import run_generalize

__all__ = ["GeneralizeParams", "GeneralizeReport", "generalize_levels", "run_generalize"]
