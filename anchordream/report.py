"""The run report: one page, ``<output>/report.html``, that shows what a run made.

It reads what the stages left in a run's output folder and changes none of it:

- per episode, the robot-only render and the generated video side by side, as ``<video>``
  elements playing the run's own ``renders/<id>.mp4`` and ``generated/<id>.mp4`` by relative
  path (the page works offline and moves with the folder);
- the expansion: accepted and rejected per reason (``expand/report.json``) and the paths
  picture the stage draws (``expand/paths.png``);
- the consistency scores of the generated videos and their histogram, where the generate
  stage's ``index.json`` entries carry a ``consistency`` field (``{"score": s, "windows": [...]}``);
- the stages' seconds and counts (``pipeline.json``).

The run writes its videos as H.264 4:4:4 (``yuv444p``, near-lossless). Chrome, Chromium and
Edge decode it; Safari does not, nor may Firefox on some systems. The page
says so when it is the case, and :func:`write_report` with ``compatible_videos`` adds H.264
``yuv420p`` copies under ``<output>/report/`` (the run's own files are left as they are) for
the page to play instead.

Everything is inline (CSS, the SVG histogram, a few lines of script to play a pair in step):
no external script, font or stylesheet. The page is written atomically.
"""

from __future__ import annotations

import html
import json
import math
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import quote

from . import atomic
from .errors import AnchorDreamError
from .pipeline import RECORD, STAGES
from .stages.expand import ADVICE
from .stages.expand import PLOT as PATHS_PLOT
from .stages.expand import REPORT as EXPAND_REPORT
from .stages.expand import STAGE as EXPAND_DIR
from .stages.generate import GENERATED
from .stages.generate import INDEX as GENERATED_INDEX
from .stages.generate import SCORES_PLOT
from .stages.render import REPORT as RENDER_REPORT
from .stages.render import RENDERS
from .version import __version__

PAGE = "report.html"
#: where the browser-playable copies go (``--compatible-videos``)
COPIES = "report"
#: episodes whose videos load their metadata with the page; the others load when played
PRELOADED = 24

#: (codec, pixel format) pairs every current browser decodes
PLAYABLE_EVERYWHERE = {("h264", "yuv420p"), ("h264", "yuvj420p"), ("vp8", "yuv420p"), ("vp9", "yuv420p"),
                       ("av1", "yuv420p")}


@dataclass
class VideoFile:
    """One mp4 of the run, as the page refers to it."""

    path: Path
    codec: str = "?"
    profile: str | None = None
    pix_fmt: str = "?"
    width: int = 0
    height: int = 0
    frames: int = 0
    fps: float = 0.0
    #: the browser-playable copy the page plays instead, if one was made
    copy: Path | None = None

    @classmethod
    def probe(cls, path: Path) -> VideoFile:
        import av

        try:
            with av.open(str(path)) as container:
                stream = container.streams.video[0]
                ctx = stream.codec_context
                return cls(path, ctx.name, ctx.profile, ctx.pix_fmt or "?",
                           ctx.width, ctx.height, stream.frames, float(stream.average_rate or 0))
        except (av.error.FFmpegError, IndexError):
            return cls(path)   # the page still links it; the browser says what it makes of it

    @property
    def plays_everywhere(self) -> bool:
        return (self.codec, self.pix_fmt) in PLAYABLE_EVERYWHERE

    def describe(self) -> str:
        codec = {"h264": "H.264", "vp9": "VP9", "av1": "AV1"}.get(self.codec, self.codec)
        profile = f" {self.profile}" if self.profile else ""
        return f"{codec}{profile} {self.pix_fmt}, {self.width}x{self.height}, {self.frames} frames at {self.fps:g} fps"


@dataclass
class Episode:
    id: str
    render: VideoFile | None
    generated: VideoFile | None
    render_entry: dict[str, Any] = field(default_factory=dict)
    generated_entry: dict[str, Any] = field(default_factory=dict)

    @property
    def consistency(self) -> float | None:
        return consistency_score(self.generated_entry)


@dataclass
class RunReport:
    """What :func:`write_report` wrote."""

    path: Path
    episodes: int
    #: one line each: what a reader of the page should know (videos a browser may not play)
    notes: list[str]


def consistency_score(entry: dict[str, Any]) -> float | None:
    """The consistency score a generate index entry carries (``{"consistency": {"score": s}}``,
    or a bare number), or None."""
    value = entry.get("consistency")
    if isinstance(value, dict):
        value = value.get("score")
    return float(value) if _is_number(value) else None


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def window_scores(entry: dict[str, Any]) -> list[float]:
    """The per-window consistency scores of an entry (numbers, or dicts with a ``score``)."""
    value = entry.get("consistency")
    windows = value.get("windows") if isinstance(value, dict) else None
    found = []
    for w in windows if isinstance(windows, list) else []:
        w = w.get("score") if isinstance(w, dict) else w
        if _is_number(w):
            found.append(float(w))
    return found


# -- reading the run --------------------------------------------------------------------

def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise AnchorDreamError(f"{path} is not valid JSON (line {exc.lineno}: {exc.msg}); "
                               "run the stage that writes it again") from None


def check_output_folder(out: Path) -> dict[str, Any]:
    """The run's record (``pipeline.json``) of the output folder ``out``; a one-line error if
    ``out`` is not a run's output folder."""
    what = "pass the folder a manifest's output.path names, where `anchordream synthesize` writes"
    if not out.exists():
        raise AnchorDreamError(f"{out} does not exist; {what}")
    if not out.is_dir():
        if out.suffix in {".yaml", ".yml"}:
            what = f"pass its output folder{_output_of(out)}"
        raise AnchorDreamError(f"{out} is a file, not a run's output folder; {what}")
    record_path = out / RECORD
    if not record_path.is_file():
        inside = sorted(p.parent for p in out.glob(f"*/{RECORD}"))
        hint = f"; did you mean {inside[0]}?" if inside else \
            f"; {what} (run `anchordream synthesize MANIFEST` first if it has not run)"
        raise AnchorDreamError(f"{out} is not a run's output folder: it has no {RECORD}{hint}")
    record = _read_json(record_path)
    if not isinstance(record, dict) or not record.get("stages"):
        raise AnchorDreamError(f"{record_path} records no stage; run `anchordream synthesize MANIFEST` "
                               "(or one of its stages) on this folder first")
    return record


def _output_of(manifest: Path) -> str:
    """How to name the output folder of the manifest at ``manifest`` (its output.path, if it loads)."""
    from .config import load_manifest

    try:
        return f": `anchordream report {load_manifest(manifest, check_files=False).output.path}`"
    except AnchorDreamError:
        return " (the manifest's output.path)"


def _episodes(out: Path) -> list[Episode]:
    renders_dir, generated_dir = out / RENDERS, out / GENERATED
    report = _read_json(renders_dir / RENDER_REPORT) if (renders_dir / RENDER_REPORT).is_file() else {}
    index = _read_json(generated_dir / GENERATED_INDEX) if (generated_dir / GENERATED_INDEX).is_file() else {}
    entries = {e["id"]: e for e in report.get("trajectories", []) if isinstance(e, dict) and "id" in e}
    # the render report's order is the trajectories' (and the dataset's episodes')
    ids = list(entries)
    found = {p.stem for folder in (renders_dir, generated_dir) for p in folder.glob("*.mp4")
             if not p.name.startswith(".")}
    ids += sorted(found - set(ids))
    episodes = []
    for i in ids:
        render, generated = renders_dir / f"{i}.mp4", generated_dir / f"{i}.mp4"
        if not (render.is_file() or generated.is_file()):
            continue
        episodes.append(Episode(i, VideoFile.probe(render) if render.is_file() else None,
                                VideoFile.probe(generated) if generated.is_file() else None,
                                entries.get(i, {}), index.get(i, {}) if isinstance(index.get(i), dict) else {}))
    return episodes


def _compatible_copies(out: Path, episodes: list[Episode]) -> None:
    """Give every video a browser cannot be counted on to play an H.264 ``yuv420p`` copy
    under ``out/report/`` (odd sizes padded by a pixel); a copy newer than its video is kept,
    copies of videos that are gone are removed."""
    import numpy as np

    from .video import read_video, write_video

    wanted = set()
    for ep in episodes:
        for video in (ep.render, ep.generated):
            if video is None or video.plays_everywhere:
                continue
            copy = out / COPIES / video.path.relative_to(out)
            wanted.add(copy)
            if not (copy.is_file() and copy.stat().st_mtime >= video.path.stat().st_mtime):
                frames, fps = read_video(video.path)
                pad = ((0, 0), (0, frames.shape[1] % 2), (0, frames.shape[2] % 2), (0, 0))
                write_video(copy, np.pad(frames, pad, mode="edge"), fps, quality="compatible")
            video.copy = copy
    for stale in (out / COPIES).glob("*/*.mp4") if (out / COPIES).is_dir() else ():
        if stale not in wanted and not stale.name.startswith("."):
            stale.unlink()


def write_report(out: str | Path, compatible_videos: bool = False) -> RunReport:
    """Write ``out/report.html`` for the run output folder ``out``; with ``compatible_videos``,
    H.264 ``yuv420p`` copies of the videos under ``out/report/`` for the page to play."""
    out = Path(out)
    record = check_output_folder(out)
    episodes = _episodes(out)
    expand_report = out / EXPAND_DIR / EXPAND_REPORT
    expansion = _read_json(expand_report) if expand_report.is_file() else None
    if compatible_videos:   # once everything is read: a run that cannot be reported gets nothing written
        _compatible_copies(out, episodes)
    notes = []
    doubtful = sorted({v.describe().split(",")[0] for ep in episodes for v in (ep.render, ep.generated)
                       if v is not None and not v.plays_everywhere and v.copy is None})
    if doubtful:
        notes.append(f"the videos are {' and '.join(doubtful)}: Chrome, Chromium and Edge play them, Safari does "
                     "not, nor may Firefox on some systems; `anchordream report --compatible-videos` adds "
                     f"H.264 yuv420p copies under {out / COPIES} for the page to play")
    page = _page(out, record, expansion, episodes, notes)
    path = atomic.write_text(out / PAGE, page)
    return RunReport(path, len(episodes), notes)


# -- the page ---------------------------------------------------------------------------

def _e(value: Any) -> str:
    return html.escape(str(value), quote=True)


def _href(out: Path, path: Path) -> str:
    return quote(path.relative_to(out).as_posix())


def _number(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.3g}" if abs(value) < 1000 else f"{value:,.0f}"
    return _e(value)


def _page(out: Path, record: dict[str, Any], expansion: dict[str, Any] | None, episodes: list[Episode],
          notes: list[str]) -> str:
    provenance = record.get("provenance", {})
    manifest = provenance.get("manifest_data", {})
    task = manifest.get("name") or (expansion or {}).get("task") or out.name
    threshold = (manifest.get("consistency") or {}).get("min_score")
    threshold = float(threshold) if _is_number(threshold) else None
    facts = [("output", str(out.resolve())), ("manifest", provenance.get("manifest")),
             ("embodiment", (provenance.get("embodiment") or {}).get("name")),
             ("prompt", manifest.get("task")),
             ("backbone", (manifest.get("backbone") or {}).get("name")),
             ("anchordream", provenance.get("anchordream")),
             ("report written", f"{time.strftime('%Y-%m-%d %H:%M:%S')} by anchordream {__version__}")]
    sections = [
        _timings_section(out, record),
        _expansion_section(out, expansion, record),
        _consistency_section(out, episodes, threshold),
        _episodes_section(out, episodes, threshold),
    ]
    return TEMPLATE.format(
        title=_e(f"{task}: anchordream run report"), task=_e(task), style=STYLE, script=SCRIPT,
        facts="".join(f"<tr><th>{_e(k)}</th><td>{_e(v)}</td></tr>" for k, v in facts if v),
        notes="".join(f'<p class="note">{_e(n[:1].upper() + n[1:])}</p>' for n in notes),
        sections="\n".join(sections))


def _timings_section(out: Path, record: dict[str, Any]) -> str:
    stages = record.get("stages", {})
    names = [s for s in STAGES if s in stages] + sorted(set(stages) - set(STAGES))
    longest = max([float(stages[s].get("seconds") or 0) for s in names] + [1e-9])
    rows = []
    for name in names:
        entry = stages[name]
        seconds = float(entry.get("seconds") or 0)
        counts = ", ".join(f"{_e(k)} {_shown(out, v)}" for k, v in entry.items()
                           if k not in {"status", "fingerprint", "seconds", "finished"})
        rows.append(f'<tr><th>{_e(name)}</th><td>{_e(entry.get("status", "?"))}</td>'
                    f'<td class="num">{seconds:.1f}</td>'
                    f'<td class="bar"><span style="width:{100 * seconds / longest:.1f}%"></span></td>'
                    f'<td class="when">{_e(str(entry.get("finished", "")).replace("T", " "))}</td>'
                    f'<td class="counts">{counts}</td></tr>')
    streamed = sum(s in stages for s in ("render", "generate", "write")) > 1
    note = ('<p class="muted">Under <code>anchordream synthesize</code> render, generate and write run as one '
            "stream: their seconds count from the stream's start and overlap.</p>") if streamed else ""
    return ('<section id="timings"><h2>Stages</h2><table class="grid"><tr><th>stage</th><th>status</th>'
            '<th>seconds</th><th></th><th>finished</th><th>counts</th></tr>'
            f'{"".join(rows)}</table>{note}</section>')


def _shown(out: Path, value: Any) -> str:
    """A recorded count as the page shows it: a list by its length, a path inside the output
    folder relative to the page."""
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_e(k)}: {_shown(out, v)}" for k, v in value.items()) + "}" if value else "none"
    if isinstance(value, list):
        return f"{len(value)}"
    if isinstance(value, str) and value.startswith(str(out.resolve()) + "/"):
        slash = "/" if Path(value).is_dir() else ""
        return f"<code>{_e(Path(value).relative_to(out.resolve()).as_posix())}{slash}</code>"
    return _number(value)


def _expansion_section(out: Path, expansion: dict[str, Any] | None, record: dict[str, Any]) -> str:
    head = '<section id="expansion"><h2>Expansion</h2>'
    if expansion is None:
        why = (f"<code>{EXPAND_DIR}/{EXPAND_REPORT}</code> is missing" if "expand" in record.get("stages", {})
               else "the expand stage has not run on this folder: the renders are of the seed demos")
        return f'{head}<p class="muted">No expansion report: {why}.</p></section>'
    generated, accepted = expansion.get("generated", 0), expansion.get("accepted", 0)
    rejected = expansion.get("rejected") or {}
    share = f" ({100 * accepted / generated:.0f}%)" if generated else ""
    rows = "".join(f'<tr><th>{_e(reason)}</th><td class="num">{_e(n)}</td>'
                   f'<td class="muted">{_e(ADVICE.get(reason, ""))}</td></tr>'
                   for reason, n in sorted(rejected.items(), key=lambda kv: -kv[1]))
    table = (f'<table class="grid"><tr><th>rejected because</th><th>trajectories</th><th>what to change</th></tr>'
             f"{rows}</table>") if rows else "<p>None rejected.</p>"
    per_seed = expansion.get("per_seed")
    summary = (f'<p class="big"><b>{_e(accepted)}</b> of {_e(generated)} expanded trajectories accepted{share}'
               f' &mdash; {len(expansion.get("seeds", []))} seed demos'
               + (f" &times; {_e(per_seed)}" if per_seed else "") + "</p>")
    counts = expansion.get("counts") or {}
    cleaning = (expansion.get("seed_cleaning") or {}).get("summary") or {}
    extra = "".join(f"<p>{label}: {', '.join(f'{_e(k)} {_number(v)}' for k, v in values.items())}</p>"
                    for label, values in (("Operators' counts", counts), ("Seed cleaning", cleaning)) if values)
    seconds = expansion.get("seconds") or {}
    operators = seconds.get("operators (summed over workers)") or {}
    if isinstance(seconds.get("total"), (int, float)):
        extra += (f"<p>{seconds['total']:.1f} s with {_e(seconds.get('workers', 1))} worker(s)"
                  + ("; operators, summed over workers: " + ", ".join(
                      f"{_e(k)} {float(v):.2g} s" for k, v in sorted(operators.items(), key=lambda kv: -kv[1]))
                     if operators else "") + "</p>")
    notes = expansion.get("notes") or []
    if notes:
        extra += "<details><summary>Notes ({})</summary><ul>{}</ul></details>".format(
            len(notes), "".join(f"<li>{_e(n)}</li>" for n in notes))
    seeds = expansion.get("seeds") or []
    if seeds:
        extra += "<details><summary>Per seed</summary><table class=\"grid\"><tr><th>seed</th><th>accepted</th>" \
                 "<th>generated</th><th>rejected</th></tr>{}</table></details>".format("".join(
                     f'<tr><td>{_e(s.get("id"))}</td><td class="num">{_e(s.get("accepted"))}</td>'
                     f'<td class="num">{_e(s.get("generated"))}</td>'
                     f'<td>{_shown(out, s.get("rejected") or {})}</td></tr>'
                     for s in seeds))
    plot = out / EXPAND_DIR / PATHS_PLOT
    picture = (f'<figure class="paths"><a href="{_href(out, plot)}"><img src="{_href(out, plot)}" '
               'alt="seed and expanded end-effector paths"></a>'
               f"<figcaption>Seed and expanded end-effector (TCP) paths "
               f"(<code>{EXPAND_DIR}/{PATHS_PLOT}</code>)</figcaption></figure>") if plot.is_file() else \
        f'<p class="muted">No paths picture (<code>{EXPAND_DIR}/{PATHS_PLOT}</code> is missing).</p>'
    return f"{head}{summary}{table}{extra}{picture}</section>"


def _consistency_section(out: Path, episodes: list[Episode], threshold: float | None) -> str:
    head = '<section id="consistency"><h2>Consistency</h2>'
    scored = [(ep, ep.consistency) for ep in episodes if ep.consistency is not None]
    if not scored:
        return (f'{head}<p class="muted">No consistency scores were computed for this run '
                f"(no entry of <code>{GENERATED}/{GENERATED_INDEX}</code> carries one).</p></section>")
    scores = [s for _, s in scored]
    stats = (f"<p>{len(scores)} of {len(episodes)} videos scored: mean {statistics.fmean(scores):.3f}, "
             f"median {statistics.median(scores):.3f}, min {min(scores):.3f}, max {max(scores):.3f}</p>")
    if threshold is not None:
        below = sum(s < threshold for s in scores)
        stats += (f"<p><code>consistency.min_score</code> {threshold:g}: {below} below it, "
                  "which the write stage leaves out of the dataset</p>")
    plot = out / GENERATED / SCORES_PLOT
    if plot.is_file():
        stats += f'<p>The generate stage\'s plot: <a href="{_href(out, plot)}">{GENERATED}/{SCORES_PLOT}</a></p>'
    lowest = sorted(scored, key=lambda pair: pair[1])[:10]
    table = ('<table class="grid"><tr><th>lowest scores</th><th>score</th></tr>' + "".join(
        f'<tr><td><a href="#ep-{_e(ep.id)}">{_e(ep.id)}</a></td><td class="num">{s:.3f}</td></tr>'
        for ep, s in lowest) + "</table>")
    picture = histogram_svg(scores, threshold)
    return f'{head}<div class="split"><div>{stats}{table}</div><div>{picture}</div></div></section>'


def histogram_svg(values: list[float], threshold: float | None = None, bins: int = 10) -> str:
    """An inline SVG histogram of ``values``: ``bins`` bins over [0, 1] when every value lies
    there (scores), else over their range; ``threshold``, if given, as a dashed line."""
    lo, hi = (0.0, 1.0) if all(0.0 <= v <= 1.0 for v in values) else (min(values), max(values))
    if hi <= lo:
        hi = lo + 1.0
    counts = [0] * bins
    for v in values:
        counts[min(bins - 1, int((v - lo) / (hi - lo) * bins))] += 1
    width, height, left, bottom, top = 420, 214, 40, 40, 10
    plot_w, plot_h = width - left - 10, height - bottom - top
    tallest = max(counts)
    bar_w = plot_w / bins
    parts = [f'<svg class="hist" viewBox="0 0 {width} {height}" width="{width}" height="{height}" role="img" '
             f'aria-label="histogram of {len(values)} consistency scores">',
             f'<line x1="{left}" y1="{top + plot_h}" x2="{left + plot_w}" y2="{top + plot_h}" class="axis"/>',
             f'<line x1="{left}" y1="{top}" x2="{left}" y2="{top + plot_h}" class="axis"/>',
             f'<text x="{left - 4}" y="{top + 4}" text-anchor="end">{tallest}</text>',
             f'<text x="{left - 4}" y="{top + plot_h}" text-anchor="end">0</text>']
    for i, n in enumerate(counts):
        h = plot_h * n / tallest
        x = left + i * bar_w
        edge = lo + (hi - lo) * i / bins
        parts.append(f'<rect x="{x + 1:.1f}" y="{top + plot_h - h:.1f}" width="{bar_w - 2:.1f}" height="{h:.1f}">'
                     f"<title>{edge:.2f} to {edge + (hi - lo) / bins:.2f}: {n}</title></rect>")
    for i in range(0, bins + 1, 2):
        x = left + i * bar_w
        parts.append(f'<text x="{x:.1f}" y="{top + plot_h + 14}" text-anchor="middle">'
                     f"{lo + (hi - lo) * i / bins:.2g}</text>")
    if threshold is not None and lo <= threshold <= hi:
        x = left + plot_w * (threshold - lo) / (hi - lo)
        parts.append(f'<line x1="{x:.1f}" y1="{top}" x2="{x:.1f}" y2="{top + plot_h}" class="threshold">'
                     f"<title>consistency.min_score {threshold:g}</title></line>"
                     f'<text x="{x + 3:.1f}" y="{top + 10}">min_score</text>')
    parts.append(f'<text x="{left + plot_w / 2:.0f}" y="{height - 4}" text-anchor="middle">consistency score</text>'
                 f'<text x="12" y="{top + plot_h / 2:.0f}" text-anchor="middle" '
                 f'transform="rotate(-90 12 {top + plot_h / 2:.0f})">videos</text></svg>')
    return "".join(parts)


def _video_cell(out: Path, video: VideoFile | None, label: str, preload: str, missing: str) -> str:
    if video is None:
        return f'<figure class="video missing"><figcaption>{_e(label)}</figcaption><p>{_e(missing)}</p></figure>'
    shown = video.copy or video.path
    return (f'<figure class="video"><figcaption>{_e(label)}</figcaption>'
            f'<video src="{_href(out, shown)}" controls muted loop playsinline preload="{preload}"'
            f' width="{video.width or 320}" height="{video.height or 240}"></video>'
            f'<p class="muted small"><a href="{_href(out, video.path)}">{_e(video.path.relative_to(out))}</a>: '
            f"{_e(video.describe())}" + (" (the page plays a yuv420p copy)" if video.copy else "") + "</p></figure>")


def _episodes_section(out: Path, episodes: list[Episode], threshold: float | None) -> str:
    head = f'<section id="episodes"><h2>Episodes ({len(episodes)})</h2>'
    if not episodes:
        return (f'{head}<p class="muted">No renders or generated videos yet: run '
                "<code>anchordream synthesize MANIFEST</code> (or its render and generate stages).</p></section>")
    later = ("" if len(episodes) <= PRELOADED else
             f'<p class="muted">Past the first {PRELOADED} episodes the videos load when played.</p>')
    cards = []
    for n, ep in enumerate(episodes):
        preload = "metadata" if n < PRELOADED else "none"
        facts = []
        entry, gen = ep.render_entry, ep.generated_entry
        if entry.get("frames"):
            facts.append(f'{_e(entry["frames"])} frames at {_number(entry.get("fps", "?"))} fps')
        for camera, seen in (entry.get("cameras") or {}).items():
            if isinstance(seen, dict) and "mean_coverage" in seen:
                facts.append(f"{_e(camera)}: robot on {100 * float(seen['mean_coverage']):.0f}% of the frame")
        warnings = "".join(f'<p class="note">{_e(w)}</p>' for w in entry.get("warnings") or [])
        if ep.consistency is not None:
            value, windows = gen["consistency"], window_scores(gen)
            mean = value.get("mean") if isinstance(value, dict) else None
            detail = [f"mean {mean:.3f}" if _is_number(mean) else "",
                      f"windows {', '.join(f'{w:.2f}' for w in windows)}" if len(windows) > 1 else ""]
            facts.append(f"<b>consistency {ep.consistency:.3f}</b>"
                         + (f" ({'; '.join(d for d in detail if d)})" if any(detail) else ""))
            if threshold is not None and ep.consistency < threshold:
                warnings += (f'<p class="note">Below <code>consistency.min_score</code> {threshold:g}: '
                             "the write stage leaves it out of the dataset.</p>")
        prompt = f'<p class="prompt">&ldquo;{_e(gen["prompt"])}&rdquo;</p>' if gen.get("prompt") else ""
        both = ('<button type="button" class="both">&#9654; play both from the start</button>'
                if ep.render and ep.generated else "")
        cards.append(
            f'<article class="episode" id="ep-{_e(ep.id)}"><h3>{_e(ep.id)}</h3>'
            f'<p class="muted">{" &middot; ".join(facts)}</p>{prompt}{warnings}<div class="pair">'
            + _video_cell(out, ep.render, "render (robot only)", preload, "no render")
            + _video_cell(out, ep.generated, "generated", preload, "not generated yet")
            + f"</div>{both}</article>")
    return f'{head}{later}{"".join(cards)}</section>'


STYLE = """
:root { color-scheme: light; --ink: #1d232a; --muted: #5d6975; --line: #d8dee4; --accent: #2f6fbd; }
* { box-sizing: border-box; }
body { margin: 0; font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: var(--ink);
       background: #f5f7f9; }
header, section { max-width: 1180px; margin: 0 auto; padding: 12px 24px; }
header { padding-top: 20px; }
h1 { margin: 0 0 8px; font-size: 24px; } h2 { border-bottom: 1px solid var(--line); padding-bottom: 4px; }
h3 { margin: 0 0 4px; font-size: 16px; font-family: ui-monospace, monospace; }
table.facts th { text-align: left; color: var(--muted); font-weight: normal; padding-right: 12px; }
table.grid { border-collapse: collapse; background: #fff; margin: 6px 0; }
table.grid th, table.grid td { border: 1px solid var(--line); padding: 3px 8px; text-align: left; vertical-align: top; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
td.bar { width: 160px; } td.bar span { display: block; height: 10px; background: var(--accent); border-radius: 2px; }
td.counts { font-size: 13px; color: var(--muted); } td.when { white-space: nowrap; }
.muted { color: var(--muted); } .small { font-size: 12px; margin: 2px 0; } .big { font-size: 18px; }
.note { background: #fff4d6; border-left: 4px solid #e0a800; padding: 6px 10px; }
.split { display: flex; flex-wrap: wrap; gap: 24px; align-items: flex-start; } .split > div { flex: 1 1 380px; }
figure { margin: 0; } figure img { max-width: 100%; background: #fff; border: 1px solid var(--line); }
figure.paths { margin-top: 10px; } figure.paths img { width: 960px; }
figcaption { font-size: 13px; color: var(--muted); }
article.episode { background: #fff; border: 1px solid var(--line); border-radius: 6px; padding: 10px 14px;
                  margin: 12px 0; }
.pair { display: grid; grid-template-columns: 1fr 1fr; gap: 12px; }
.video video { width: 100%; height: auto; background: #111; image-rendering: pixelated; }
.video.missing p { background: #eee; padding: 30px; text-align: center; color: var(--muted); }
.prompt { font-style: italic; margin: 2px 0; }
button.both { margin-top: 6px; font: inherit; padding: 3px 10px; cursor: pointer; }
svg.hist rect { fill: var(--accent); } svg.hist .axis { stroke: var(--muted); }
svg.hist .threshold { stroke: #c0392b; stroke-dasharray: 4 3; }
svg.hist text { font-size: 11px; fill: var(--muted); }
code { background: #eef1f4; padding: 0 3px; border-radius: 3px; }
"""

#: play a pair in step; say so where this browser cannot decode a video
SCRIPT = """
document.querySelectorAll("article.episode").forEach(function (card) {
  var videos = card.querySelectorAll("video");
  var button = card.querySelector("button.both");
  if (button) button.addEventListener("click", function () {
    videos.forEach(function (v) { v.currentTime = 0; v.play().catch(function () {}); });
  });
  videos.forEach(function (v) {
    v.addEventListener("error", function () {
      var p = document.createElement("p");
      p.className = "note";
      p.textContent = "This browser cannot play this video; open the page in Chrome, Chromium or Edge, " +
        "or run `anchordream report --compatible-videos` for browser-playable copies.";
      v.insertAdjacentElement("afterend", p);
    });
  });
});
"""

TEMPLATE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{title}</title>
<style>{style}</style>
</head>
<body>
<header>
<h1>{task}</h1>
<table class="facts">{facts}</table>
{notes}
</header>
{sections}
<script>{script}</script>
</body>
</html>
"""
