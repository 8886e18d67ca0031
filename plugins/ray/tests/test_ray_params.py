"""The ray executor's parameters, its listing without ray, and one-line errors (no Ray running)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys

import pytest
from anchordream_ray.params import RayParams
from pydantic import ValidationError

from anchordream.errors import AnchorDreamError
from anchordream.plugins import get_manager


def test_params_are_validated_like_the_process_executors():
    assert RayParams(address="auto", actors=2, num_gpus_per_actor=1).actors == 2
    with pytest.raises(ValidationError, match="extra"):
        RayParams(adress="auto")
    with pytest.raises(ValidationError, match="num_cpus size a Ray started on this machine"):
        RayParams(address="auto", num_cpus=4)
    with pytest.raises(ValidationError):
        RayParams(actors=0)


def test_without_ray_it_is_listed_unavailable_with_the_pip_command(monkeypatch):
    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "ray" else find_spec(name, *a))
    component = get_manager().get("executor", "ray")
    assert component.status == "unavailable"
    assert component.hint == "pip install 'ray>=2.60'"
    assert component.plugin.distribution == "anchordream-ray"


def test_listing_plugins_and_loading_a_manifest_import_no_ray():
    code = ("import sys; from anchordream.plugins import get_manager; import anchordream.pipeline; "
            "get_manager().listing(); get_manager().get('executor', 'ray').params_model; "
            "print('ray' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=120)
    assert done.stdout.strip() == "False", done.stderr


def test_no_cluster_at_the_address_is_one_line_saying_what_to_do():
    import ray
    from anchordream_ray.executor import RayExecutor

    assert not ray.is_initialized()
    with pytest.raises(AnchorDreamError) as error:
        RayExecutor(address="auto")
    message = str(error.value)
    assert "\n" not in message and "no Ray cluster at 'auto'" in message and "ray start --head" in message
    assert not ray.is_initialized()
