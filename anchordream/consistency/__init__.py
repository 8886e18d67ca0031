"""Which generated demos to trust: does the video show the robot where its render put it?

A generated video whose robot drifts from its trajectory teaches a policy the wrong action,
and the robot-only render says where the robot must be in every frame. A small robot
segmenter per task (:mod:`.segmenter`), trained on the seed demos' real frames, each labelled
by the render of its own trajectory from the calibrated cameras (:mod:`.training`), finds the
robot in every generated frame; the score of a generated window is the IoU of that mask with
the render's, an episode's score its worst window's (:mod:`.score`). The generate stage
writes the scores into ``generated/index.json`` and plots their distribution, the write
stage carries them into the dataset's provenance and leaves out the episodes below
``consistency.min_score`` (:mod:`.filtering`).

Nothing here imports torch at import time: the segmenter's functions import it when called.
"""
