"""Demo tasks are plugins' components like any other: listed, looked up by name, refused by name."""

from __future__ import annotations

import json

import pytest


def test_the_demos_are_registered_and_listed(capsys):
    from anchordream.cli import main

    assert main(["plugins", "--json"]) == 0
    rows = {(r["kind"], r["name"]): r for r in json.loads(capsys.readouterr().out)}
    assert rows[("demo", "piper")]["distribution"] == "anchordream" and rows[("demo", "piper")]["status"] == "ok"
    pytest.importorskip("anchordream_robosuite", reason="the robosuite plugin is not installed")
    assert rows[("demo", "lift")]["distribution"] == "anchordream-robosuite"


def test_an_unknown_demo_is_a_one_line_error_naming_the_known_ones(tmp_path, capsys):
    from anchordream.cli import main

    assert main(["demo", "--task", "lifts", "--out", str(tmp_path / "out")]) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "unknown demo 'lifts'" in err and "piper" in err
    assert not (tmp_path / "out").exists()   # nothing written for a task that does not exist
