"""The unet segmenter on its own: it learns a mask it was shown on frames it was not, a
resumed training ends where an uninterrupted one does, and what it writes loads back.

The frames are synthetic and small: a wooden table, a grey "arm" (a bar from a fixed base to a
moving hand, in shades like the links of a robot) and a dark distractor box.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from anchordream.consistency.labels import LabelledFrames
from anchordream.consistency.score import iou

SIZE = 32
PARAMS = {"steps": 60, "batch_size": 8, "width": 6, "learning_rate": 0.01, "checkpoint_every": 20, "holdout": 0.25}


def arm_frames(episodes: int = 8, frames: int = 10, seed: int = 0) -> LabelledFrames:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[:SIZE, :SIZE]
    images, masks, index = [], [], []
    for e in range(episodes):
        table = rng.uniform((130, 70, 40), (230, 170, 120))   # wood of some shade
        start, end = rng.uniform(6, SIZE - 6, 2), rng.uniform(6, SIZE - 6, 2)
        box = rng.integers(2, SIZE - 8, 2)
        for t in np.linspace(0, 1, frames):
            hand = start + t * (end - start)
            base = np.array([SIZE - 2.0, SIZE / 2])
            # distance of each pixel to the segment base -> hand
            d = hand - base
            u = np.clip(((yy - base[0]) * d[0] + (xx - base[1]) * d[1]) / (d @ d), 0, 1)
            mask = np.hypot(yy - base[0] - u * d[0], xx - base[1] - u * d[1]) < 2.5
            image = np.broadcast_to(table, (SIZE, SIZE, 3)).copy()
            image[box[0]:box[0] + 6, box[1]:box[1] + 6] = 40
            image[mask] = (70 + 120 * u[mask])[:, None]
            images.append(np.clip(image + rng.normal(0, 5, image.shape), 0, 255).astype(np.uint8))
            masks.append(mask)
            index.append(e)
    return LabelledFrames(np.stack(images), np.stack(masks), np.array(index), [f"ep{e}" for e in range(episodes)])


@pytest.fixture(scope="module")
def data():
    return arm_frames()


def segmenter(**params):
    from anchordream_segmenter.component import UNetSegmenter

    return UNetSegmenter(**{**PARAMS, **params})


def test_it_learns_the_arm_on_held_out_frames(tmp_path, data):
    log = segmenter().train(lambda: data, tmp_path)
    held = data.subset({6, 7})
    predicted = segmenter().load(tmp_path).masks(held.frames)
    assert iou(predicted, held.masks) == pytest.approx(log["holdout_iou"], abs=1e-3)
    assert log["holdout_iou"] > 0.6 > 0.3 + iou(np.ones_like(held.masks), held.masks)
    record = json.loads((tmp_path / "segmenter.json").read_text())
    assert record["trained_on"]["held_out"] == ["ep6", "ep7"] and record["view_size"] == [SIZE, SIZE]
    # another frame size is resized to the training views' and back
    assert segmenter().load(tmp_path).masks(np.repeat(np.repeat(held.frames[:2], 2, 1), 2, 2)).shape == (2, 64, 64)


def test_a_resumed_training_ends_with_the_weights_of_one_that_never_stopped(tmp_path, data):
    from anchordream_segmenter.training import latest_checkpoint

    short = {"steps": 8, "checkpoint_every": 3}
    whole = segmenter(**short).train(lambda: data, tmp_path / "whole")

    class Stop(Exception):
        pass

    def stop(step, loss):
        if step == 5:
            raise Stop

    with pytest.raises(Stop):
        segmenter(**short).train(lambda: data, tmp_path / "stopped", progress=stop)
    assert latest_checkpoint(tmp_path / "stopped").name == "step-3"
    resumed = segmenter(**short).train(lambda: data, tmp_path / "stopped")
    assert (resumed["started_at"], resumed["step"]) == (3, 8) and resumed["loss"] == whole["loss"]
    a, b = segmenter().load(tmp_path / "whole").weights, segmenter().load(tmp_path / "stopped").weights
    assert all(np.array_equal(a[k].numpy(), b[k].numpy()) for k in a)
    assert json.loads((tmp_path / "whole" / "segmenter.json").read_text())["weights_sha256"] == \
        json.loads((tmp_path / "stopped" / "segmenter.json").read_text())["weights_sha256"]
    # trained to its steps: a call again trains nothing; --restart starts over
    again = segmenter(**short).train(lambda: pytest.fail("read the frames again"), tmp_path / "whole")
    assert again["started_at"] == again["step"] == 8
    fresh = segmenter(**{**short, "steps": 2}).train(lambda: data, tmp_path / "whole", restart=True)
    assert fresh["started_at"] == 0 and len(fresh["loss"]) == 2


def test_parameters_are_a_few_tens_of_thousands():
    from anchordream_segmenter.network import init_weights, parameter_count

    assert parameter_count(12) == sum(w.numel() for w in init_weights(12).values())
    assert 30_000 < parameter_count(12) < 100_000


def test_a_folder_it_did_not_train_is_refused(tmp_path):
    from anchordream.errors import AnchorDreamError

    with pytest.raises(AnchorDreamError, match="anchordream consistency train"):
        segmenter().load(tmp_path)
