"""`anchordream report OUTPUT`: one offline page, OUTPUT/report.html, of what a run made (see report.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def print_report(report) -> None:
    """The lines a command prints after writing the page: where it is, and its notes."""
    for note in report.notes:
        typer.echo(f"note: {note}", err=True)
    print(f"report: {report.path} ({report.episodes} episodes; open it in a browser)")


def report_command(
    output: Annotated[Path, typer.Argument(help="A run's output folder (the manifest's output.path).")],
    compatible_videos: Annotated[bool, typer.Option(
        "--compatible-videos", help="Also write H.264 yuv420p copies of the videos under OUTPUT/report/ "
                                    "for browsers that cannot play the run's 4:4:4 files (Safari).")] = False,
) -> None:
    """Write OUTPUT/report.html, the run's page to open in a browser (offline).

    Per episode the render and the generated video side by side; the expansion's accepted
    and rejected counts and its paths; consistency scores, if computed; stage timings. A
    folder that is not a run's output is refused in one line, and nothing is written.
    """
    from ..report import write_report

    print_report(write_report(output, compatible_videos=compatible_videos))
