"""Training of the anchored Cosmos-Predict2 model on (real video, robot-only render) pairs:
LoRA fine-tuning of a pretrained model, or every weight of one built from scratch.

One idea per module: :mod:`.settings`, :mod:`.window_latents` (the VAE latents of the windows,
cached once), :mod:`.batches`, :mod:`.objective`, :mod:`.trainer` (the loop), :mod:`.checkpoints`,
:mod:`.loss_log`, :mod:`.token_reliance` (what a trained model's trajectory tokens carry); :func:`build_trainer`
builds it for a run.

The data is the core's (:func:`anchordream.stages.training_data.training_pairs`): for each
seed episode, the real camera videos and the robot-only render of the same joint trajectory
from the same cameras at the videos' size, both tiled by the run's one layout, as the
backbone tiles renders, read one episode at a time; the run's prompt (T5 embeddings, cached;
T5 is released once they are) and the trajectory features from the run's embodiment. Frames
the model cannot take at their size are resized to the size generation uses (and the same
resize). Each sample is a random window of the backbone's window length, starting at a
multiple of ``window_stride`` and padded with the last frame like the backbone pads; the VAE
latents of every such window are encoded once into ``train.output/latents/``, episode by
episode, and streamed from there.

Data parallel (:mod:`.distributed`): under ``accelerate launch`` each process (one per GPU,
or ``--cpu`` processes) trains the same model on its share of each step's global batch,
through accelerate's DDP or FSDP; every sample's randomness comes from (seed, step, sample),
so any number of processes gives the losses and the adapter of one (to float rounding).

The loss is Cosmos-Predict2's Video2World training objective in the parametrisation of the
sampler in :mod:`.pipeline` (:mod:`.objective`): log-normal sigma scaled by the square root
of the window's latent frames, the EDM weighting and loss scale, 0 to 2 clean conditioning
latent frames, text (and optionally trajectory) dropout. ``object_weight`` (off by default)
weighs up the latent positions that show the scene's objects (:mod:`.object_weights`), for a
model trained from scratch whose objects are a few pixels of the frame.

Trained (``train.params.mode``): ``lora``, the LoRA matrices, the patch embedding and the
trajectory embedder (when the model is conditioned on trajectories), all else frozen;
``full``, every transformer weight (the model folder ``anchordream-cosmos-init`` builds).
Checkpoints (adapter or whole transformer, AdamW state, loss log; safetensors and JSON) go to
``train.output/checkpoints/step-NNNNNN/``; the final adapter to ``train.output/adapter/``, or
the final model folder to ``train.output/model/``. Every sample draws its data from
``(seed, step, sample)`` alone, so a run resumed from a checkpoint makes the same adapter (or
model) as one that never stopped.
"""

from __future__ import annotations

from anchordream.errors import AnchorDreamError
from anchordream.stages.training_data import training_pairs

from ..backbone import CosmosBackbone
from ..params import CosmosParams
from ..train_params import TrainParams
from .distributed import accelerator_for, process_device
from .settings import TrainSettings
from .trainer import CosmosTrainer

__all__ = ["CosmosTrainer", "TrainSettings", "build_trainer"]


def build_trainer(run, *, restart: bool = False) -> CosmosTrainer:
    """The trainer for a run context: its seeds, embodiment, cameras, layout, render, backbone and train sections."""
    manifest = run.manifest
    if manifest.train is None:
        raise AnchorDreamError("the manifest has no train: section; add one (steps, learning_rate, output, ...)")
    train = manifest.train
    backbone_params = CosmosParams.model_validate(manifest.backbone_params())   # defaults filled in
    if backbone_params.lora:
        raise AnchorDreamError("backbone.lora is set: training starts from the base model; remove the adapters "
                               "(to continue a run, keep its train.output: it resumes from the last checkpoint)")
    params = TrainParams.model_validate(train.params)   # checked with file:line by the manifest checks already
    generation = manifest.backbone.generation
    settings = TrainSettings(steps=train.steps, learning_rate=train.learning_rate, batch_size=train.batch_size,
                             lora_rank=train.lora_rank, lora_alpha=train.lora_alpha, window=generation.window,
                             condition_frames=generation.condition_frames, params=params)
    accelerator = accelerator_for(backbone_params.device)   # before the model: it says which device is ours
    backbone = CosmosBackbone(
        run.embodiment, model=backbone_params.model, device=process_device(accelerator, backbone_params.device),
        dtype="float32",
        anchor_init=train.anchor_init, trajectory_length=backbone_params.trajectory_length,
        use_trajectory=backbone_params.use_trajectory, max_sequence_length=backbone_params.max_sequence_length,
        trajectory_features=backbone_params.trajectory_features, trajectory_padding=backbone_params.trajectory_padding,
        rope_fps_modulation=backbone_params.rope_fps_modulation,
        safety_checker="none",   # training generates no video: nothing to check
        text_cache=backbone_params.text_cache or train.output / "text_cache")
    if backbone.transformer.config.anchor_channels:   # the renders it learns from, kept in what it publishes
        backbone.transformer.register_to_config(
            render_key_state_ghost=float(manifest.render.params.get("key_state_ghost", 0.0)))
    # the features the model's embedder takes (a released RoboCasa model's are finger_joints)
    embedder = backbone.transformer.trajectory_embedder
    episodes = training_pairs(run, embedder.mode if embedder is not None else "opening")
    if not len(episodes):
        raise AnchorDreamError(f"the seed dataset {manifest.seed.path} has no episodes to train on")
    return CosmosTrainer(backbone, episodes, settings, train.output, accelerator=accelerator, restart=restart)
