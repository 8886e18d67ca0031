"""anchordream-segmenter: the robot segmenter that tells which generated demos to trust.

This module only registers the name and the light parameter model; torch is imported when
the segmenter is first trained or loaded.
"""

from anchordream import hookimpl

from .params import UNetParams


@hookimpl
def anchordream_register_segmenters(register):
    register("unet", "anchordream_segmenter.component:UNetSegmenter", params=UNetParams, requires={"torch": "torch"},
             description="a small U-Net trained on the seed demos' frames, labelled by their renders' robot masks")
