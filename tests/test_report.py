"""`anchordream report OUTPUT`: the run's page, what it shows, and that a browser plays it."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from anchordream.cli import main
from anchordream.report import PAGE, VideoFile, write_report

from .browser import MEDIA_STATES, Browser, find_chromium


@pytest.fixture(scope="module")
def run(tmp_path_factory, tiny_task) -> Path:
    """The tiny task synthesized by the command line; its output folder (with the page)."""
    manifest = tiny_task(tmp_path_factory.mktemp("report"))
    assert main(["synthesize", str(manifest)]) == 0
    return manifest.parent / "out"


@pytest.fixture
def scored(run, tmp_path) -> Path:
    """A copy of the run whose generate index carries consistency scores (as the generate
    stage's scorer writes them, with a ``consistency.min_score``) and whose expansion
    rejected some trajectories."""
    out = shutil.copytree(run, tmp_path / "out", symlinks=True)
    index_path = out / "generated" / "index.json"
    index = json.loads(index_path.read_text())
    for (i, entry), score in zip(sorted(index.items()), (0.25, 0.875)):
        entry["consistency"] = {"score": score, "mean": score + 0.025, "windows": [score, score + 0.05],
                                "segmenter": "0123456789abcdef"}
    index_path.write_text(json.dumps(index))
    record = json.loads((out / "pipeline.json").read_text())
    record["provenance"]["manifest_data"]["consistency"] = {"segmenter": "segmenter", "min_score": 0.5}
    (out / "pipeline.json").write_text(json.dumps(record))
    report_path = out / "expand" / "report.json"
    report = json.loads(report_path.read_text())
    report["generated"] += 3
    report["rejected"] = {"ik_error": 2, "self_collision": 1}
    report_path.write_text(json.dumps(report))
    (out / PAGE).unlink()
    return out


def page(out: Path) -> str:
    return (out / PAGE).read_text()


def test_synthesize_writes_the_page_with_episodes_expansion_and_timings(run, capsys):
    text = page(run)
    ids = sorted(p.stem for p in (run / "renders").glob("*.mp4"))
    assert len(ids) == 2
    for i in ids:   # the run's own files, by relative path
        assert f'src="renders/{i}.mp4"' in text and f'src="generated/{i}.mp4"' in text
    assert '<img src="expand/paths.png"' in text
    assert "<b>2</b> of 2 expanded trajectories accepted" in text and "None rejected." in text
    for stage in ("expand", "render", "generate", "write"):
        assert f"<th>{stage}</th><td>done</td>" in text
    assert "No consistency scores were computed for this run" in text
    assert "<script src" not in text and "<link" not in text and "http://" not in text and "https://" not in text
    # the run's videos are H.264 4:4:4, which not every browser plays: the page says so
    assert VideoFile.probe(run / "renders" / f"{ids[0]}.mp4").pix_fmt == "yuv444p"
    assert "Safari" in text


def test_scores_and_their_histogram_are_shown_when_the_index_carries_them(scored):
    report = write_report(scored)
    text = page(scored)
    assert report.episodes == 2
    assert '<svg class="hist"' in text and "2 of 2 videos scored" in text
    assert "consistency 0.250</b> (mean 0.275; windows 0.25, 0.30)" in text and "consistency 0.875" in text
    assert "mean 0.562" in text and "min 0.250" in text
    # consistency.min_score: the line on the histogram, the episode below it marked
    assert 'class="threshold"' in text and "<code>consistency.min_score</code> 0.5: 1 below it" in text
    assert text.count("the write stage leaves it out of the dataset") == 1
    assert "<th>ik_error</th><td class=\"num\">2</td>" in text and "<th>self_collision</th>" in text
    assert "<b>2</b> of 5 expanded trajectories accepted (40%)" in text
    assert "No consistency scores" not in text


def test_compatible_copies_go_under_report_and_leave_the_run_s_files_alone(scored, capsys):
    videos = sorted(scored.glob("*/*.mp4"))
    before = {p: p.read_bytes() for p in videos}
    assert main(["report", str(scored), "--compatible-videos"]) == 0
    assert f"report: {scored / PAGE} (2 episodes" in capsys.readouterr().out
    assert {p: p.read_bytes() for p in sorted(scored.glob("*/*.mp4")) if "report" not in p.parts} == before
    copies = sorted((scored / "report").glob("*/*.mp4"))
    assert len(copies) == 4
    probed = VideoFile.probe(copies[0])
    assert (probed.codec, probed.pix_fmt, probed.width % 2) == ("h264", "yuv420p", 0)
    text = page(scored)
    assert all(f'src="report/{c.parent.name}/{c.name}"' in text for c in copies) and "Safari" not in text


@pytest.mark.parametrize("case", ["missing", "parent", "empty", "manifest"])
def test_a_folder_that_is_not_a_run_output_gets_one_line_and_nothing_written(run, tmp_path, capsys, case):
    target = {"missing": tmp_path / "nowhere", "parent": run.parent, "empty": tmp_path,
              "manifest": run.parent / "manifest.yaml"}[case]
    listing = sorted(target.parent.rglob("*")) if target.exists() else None
    assert main(["report", str(target)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    expected = {"missing": "does not exist", "parent": f"no pipeline.json; did you mean {run}?",
                "empty": "no pipeline.json", "manifest": f"`anchordream report {run.resolve()}`"}[case]
    assert expected in lines[0]
    if listing is not None:
        assert sorted(target.parent.rglob("*")) == listing


@pytest.mark.skipif(find_chromium() is None, reason="Chromium is not installed (Debian: apt-get install chromium); "
                                                   "the page's browser check needs it")
@pytest.mark.parametrize("which", ["run", "scored"])
def test_chromium_loads_the_page_without_errors_and_plays_its_videos(run, scored, which):
    out = run if which == "run" else scored
    if which == "scored":
        write_report(out)
    with Browser() as browser:
        browser.open((out / PAGE).resolve().as_uri())
        states = browser.evaluate(MEDIA_STATES)
        assert browser.errors() == []
    assert len(states["videos"]) == 4
    for video in states["videos"]:
        # readyState 2: a frame decoded, so the codec plays here, not only the container read
        assert video["error"] is None and video["readyState"] >= 2 and video["duration"] > 0, video
        assert (video["width"], video["height"]) == (32, 32)
    assert [i["width"] > 0 for i in states["images"]] == [True]
