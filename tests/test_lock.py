"""scripts/lock reads versions out of the file names a package index serves (wheel and sdist
names as PyPI publishes them), and constraints.txt is what make setup can install hash-checked."""

from __future__ import annotations

import importlib.machinery
import importlib.util
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _lock():
    loader = importlib.machinery.SourceFileLoader("lock_script", str(ROOT / "scripts" / "lock"))
    spec = importlib.util.spec_from_loader("lock_script", loader)
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module


def test_versions_come_out_of_published_file_names():
    lock = _lock()
    assert lock.file_version("torch-2.14.1-cp312-cp312-manylinux_2_28_x86_64.whl", "torch") == "2.14.1"
    assert lock.file_version("nvidia_cublas-13.1.1.3-py3-none-manylinux_2_27_x86_64.whl", "nvidia-cublas") == "13.1.1.3"
    assert lock.file_version("PyYAML-6.0.2.tar.gz", "pyyaml") == "6.0.2"          # an old sdist's capitals
    assert lock.file_version("pybullet-3.2.7.tar.gz", "pybullet") == "3.2.7"
    assert lock.file_version("torchvision-0.29.1-cp312-cp312-win_amd64.whl", "torch") is None   # another project
    assert lock.canonical("Farama_Notifications") == "farama-notifications"


def test_constraints_pin_every_package_once_with_hashes():
    text = (ROOT / "constraints.txt").read_text()
    assert re.search(r"^# locked-for: cpython-3\.\d+-\w+-\w+$", text, re.M)
    lines = [line for line in text.splitlines() if line and not line.startswith("#")]
    names = [line.split("==")[0] for line in lines]
    assert len(names) == len(set(names)) and {"torch", "pybullet", "robosuite", "lerobot"} <= set(names)
    for line in lines:   # one line a package: name==version and at least one sha256
        assert re.fullmatch(r"[a-z0-9-]+==\S+( --hash=sha256:[0-9a-f]{64})+", line), line[:80]
