"""scripts/system-packages, the Debian side of make setup, on a machine that lacks the packages:
as a user who cannot install them it prints one apt-get line that works when pasted (sudo on
both commands), never fails the setup, and --check says what is missing with exit 1.

dpkg-query, id and sudo are shimmed on PATH, so the test runs as any user and installs nothing."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "system-packages"
PACKAGES = "libosmesa6 libegl1 libegl-mesa0 libgl1-mesa-dri libgles2 ffmpeg chromium"

pytestmark = pytest.mark.skipif(shutil.which("bash") is None, reason="bash is not installed")


def _shims(tmp_path: Path, *, installed: set[str], uid: int) -> dict:
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    listed = " ".join(sorted(installed))
    shims = {
        # dpkg-query -W -f='${Status}' PACKAGE: "install ok installed" for the installed ones
        "dpkg-query": f'for p in {listed}; do [ "${{!#}}" = "$p" ] && {{ printf "install ok installed"; exit 0; }}; done; exit 1',
        "id": f"echo {uid}",
        "sudo": "exit 1",                      # sudo that asks for a password: -n fails
        "apt-get": f"echo apt-get \"$@\" >> {tmp_path / 'apt.log'}",
    }
    for name, body in shims.items():
        path = bin_dir / name
        path.write_text(f"#!/usr/bin/env bash\n{body}\n")
        path.chmod(0o755)
    return {**os.environ, "PATH": f"{bin_dir}:{os.environ['PATH']}"}


def _run(env: dict, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(SCRIPT), *args], env=env, capture_output=True, text=True, cwd=ROOT)


def test_a_user_who_cannot_install_gets_one_line_that_works_pasted(tmp_path):
    env = _shims(tmp_path, installed={"libegl1", "libegl-mesa0", "libgl1-mesa-dri", "libgles2", "chromium"}, uid=1000)
    done = _run(env)
    assert done.returncode == 0, done.stderr            # never fails the setup
    line = done.stdout.strip()
    assert line.startswith("warning: missing Debian packages: libosmesa6 ffmpeg;"), line
    assert line.endswith("To install: sudo apt-get update && sudo apt-get install -y --no-install-recommends libosmesa6 ffmpeg")
    assert len(done.stdout.strip().splitlines()) == 1
    assert not (tmp_path / "apt.log").exists()          # nothing was run

    check = _run(env, "--check")
    assert check.returncode == 1
    assert check.stdout.strip() == ("missing Debian packages: libosmesa6 ffmpeg; run: sudo apt-get update && "
                                    "sudo apt-get install -y --no-install-recommends libosmesa6 ffmpeg")


def test_root_installs_what_is_missing_after_an_update(tmp_path):
    env = _shims(tmp_path, installed=set(), uid=0)
    done = _run(env)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[0] == f"installing Debian packages: {PACKAGES}"
    calls = (tmp_path / "apt.log").read_text().splitlines()
    assert calls == ["apt-get update -qq", f"apt-get install -y -qq --no-install-recommends {PACKAGES}"]


def test_it_is_silent_when_everything_is_there(tmp_path):
    env = _shims(tmp_path, installed=set(PACKAGES.split()), uid=1000)
    done = _run(env)
    assert (done.returncode, done.stdout, done.stderr) == (0, "", "")
    assert _run(env, "--check").returncode == 0
