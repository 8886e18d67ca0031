"""Data parallel training: two gloo processes on the CPU (torchrun, accelerate's MULTI_CPU) against one process.

Two scripted PiPER demos (each process encodes one of them into the latent cache, and reads
both), the tiny random Cosmos model, a global batch of 4: two processes of 2 samples each must
give the per-step losses (the global batch's mean) and the adapter of one process drawing all 4.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from safetensors import safe_open

from anchordream.cli import main
from anchordream.errors import AnchorDreamError

from .conftest import TRAIN_WINDOW, adapter_weights, train_manifest


def write_manifest(root, output, *, steps=4, batch_size=4):
    # dropout high enough that both kinds of sample occur in 4 steps of 4
    return train_manifest(root, output, steps=steps, batch_size=batch_size, window_stride=2, text_dropout=0.5)


def launch(manifest: Path, processes: int, *, sharded: bool = False) -> subprocess.CompletedProcess:
    """`anchordream train` in ``processes`` gloo processes on the CPU: torchrun, as `accelerate launch`
    starts them on GPUs (whose own CPU path is a single process unless run through mpirun);
    ``sharded``: the model sharded as FSDP2 shards it (fsdp_on_cpu.py)."""
    env = {**os.environ, "ACCELERATE_USE_CPU": "true", "OMP_NUM_THREADS": "1", "ANCHORDREAM_PROGRESS": "0"}
    program = [str(Path(__file__).with_name("fsdp_on_cpu.py"))] if sharded else ["-m", "anchordream.cli", "train"]
    return subprocess.run(
        [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", str(processes),
         *program, str(manifest)],
        cwd=manifest.parent, env=env, capture_output=True, text=True, timeout=300, check=False)


@pytest.fixture(scope="module")
def runs(train_folder):
    """The same training in one process (here) and in two (torchrun); the second's output."""
    assert main(["train", str(write_manifest(train_folder, "one"))]) == 0
    return launch(write_manifest(train_folder, "two"), 2)


def test_two_gloo_processes_give_the_losses_and_adapter_of_one(train_folder, runs):
    done = runs
    assert done.returncode == 0, done.stderr[-3000:]
    # the main process reports, once
    assert [line for line in done.stdout.splitlines() if line.startswith("trained")] == [
        next(line for line in done.stdout.splitlines() if line.startswith("trained 4/4 steps"))]

    one, two = (json.loads((train_folder / name / "loss.json").read_text()) for name in ("one", "two"))
    assert (one["processes"], two["processes"]) == (1, 2) and two["steps"] == [1, 2, 3, 4]
    np.testing.assert_allclose(two["loss"], one["loss"], rtol=1e-5)
    assert len(set(one["loss"])) == 4   # four different batches, not one repeated
    ours, theirs = adapter_weights(train_folder / "two" / "adapter"), adapter_weights(train_folder / "one" / "adapter")
    assert ours.keys() == theirs.keys()
    for name in ours:
        np.testing.assert_allclose(ours[name], theirs[name], rtol=1e-4, atol=1e-6, err_msg=name)
    assert any(np.abs(ours[n]).max() > 0 for n in ours if "lora_B" in n)   # trained, not the zero init

    # what the main process alone writes is there once; the cache holds every episode's file
    assert sorted(p.name for p in (train_folder / "two" / "checkpoints").iterdir()) == ["step-000002", "step-000004"]
    cached = sorted(p.name for p in (train_folder / "two" / "latents").glob("*.safetensors"))
    assert cached == sorted(p.name for p in (train_folder / "one" / "latents").glob("*.safetensors")) and len(cached) == 2
    leftovers = [p for p in (train_folder / "two").rglob(".*") if p.name.endswith((".tmp", ".old"))]
    assert not leftovers


def test_a_sharded_model_resumes_a_run_and_ends_where_one_process_does(train_folder, runs):
    """FSDP2 (fully_shard, as accelerate applies it) continues the 2-process run from its step-2
    checkpoint: AdamW's state goes back as shards, the steps run on shards, the checkpoint and
    the adapter are gathered whole; the result is still the one-process run's."""
    assert runs.returncode == 0, runs.stderr[-3000:]
    one = train_folder / "one"
    shutil.copytree(train_folder / "two", train_folder / "sharded")
    shutil.rmtree(train_folder / "sharded" / "checkpoints" / "step-000004")
    shutil.rmtree(train_folder / "sharded" / "adapter")
    done = launch(write_manifest(train_folder, "sharded"), 2, sharded=True)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "trained 4/4 steps (resumed at step 2)" in done.stdout
    log = json.loads((train_folder / "sharded" / "loss.json").read_text())
    np.testing.assert_allclose(log["loss"], json.loads((one / "loss.json").read_text())["loss"], rtol=1e-5)
    ours, theirs = adapter_weights(train_folder / "sharded" / "adapter"), adapter_weights(one / "adapter")
    assert ours.keys() == theirs.keys()
    for name in ours:
        np.testing.assert_allclose(ours[name], theirs[name], rtol=1e-4, atol=1e-6, err_msg=name)
    with safe_open(str(train_folder / "sharded" / "checkpoints" / "step-000004" / "optimizer.safetensors"), "pt") as f:
        expected = safe_open(str(one / "checkpoints" / "step-000004" / "optimizer.safetensors"), "pt")
        assert set(f.keys()) == set(expected.keys())   # whole tensors, every trained parameter's
        for key in f.keys():  # noqa: SIM118 (a handle)
            assert f.get_slice(key).get_shape() == expected.get_slice(key).get_shape(), key


def test_a_global_batch_that_does_not_split_over_the_processes_is_one_line(train_folder):
    from anchordream_cosmos.backbone import CosmosBackbone
    from anchordream_cosmos.train_params import TrainParams
    from anchordream_cosmos.training import CosmosTrainer, TrainSettings

    class ThreeProcesses:   # what the trainer asks of accelerate before anything else
        num_processes, process_index = 3, 0

    settings = TrainSettings(steps=1, learning_rate=1e-3, batch_size=4, lora_rank=4, lora_alpha=4, window=TRAIN_WINDOW,
                             condition_frames=1, params=TrainParams())
    backbone = CosmosBackbone(None, model=train_folder / "model", device="cpu", safety_checker="none")
    with pytest.raises(AnchorDreamError, match=r"^train.batch_size 4 \(the global batch\) does not split over 3 "
                                               r"processes; make it a multiple of 3$"):
        CosmosTrainer(backbone, [], settings, train_folder / "unsplit", accelerator=ThreeProcesses())
    assert not (train_folder / "unsplit").exists()
