"""anchordream-cosmos: the Cosmos-Predict2 Video2World backbone, anchored on robot renders.

This module only registers names (and the light pydantic parameter model); torch and
diffusers are imported when the backbone is first built.
"""

from anchordream import hookimpl

from .params import CosmosParams
from .train_params import TrainParams

REQUIRES = {"torch": "torch", "torchvision": "torchvision", "diffusers": "diffusers",
            "transformers": "transformers", "peft": "peft", "accelerate": "accelerate"}


@hookimpl
def anchordream_register_backbones(register):
    register("cosmos", "anchordream_cosmos.backbone:CosmosBackbone", params=CosmosParams,
             requires=REQUIRES,
             description="Cosmos-Predict2 Video2World anchored on robot renders and trajectories")


@hookimpl
def anchordream_register_trainers(register):
    register("cosmos", "anchordream_cosmos.training:build_trainer", params=TrainParams, requires=REQUIRES,
             description="LoRA (+ patch and trajectory embedders), or every weight (mode full), on real video / "
                         "render pairs")
