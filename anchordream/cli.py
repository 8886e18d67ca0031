"""`anchordream ...`: the command line.

User errors (:class:`anchordream.AnchorDreamError`) print one ``error:`` line each (a
manifest's several mistakes, several lines) and exit 2; ``--debug`` shows the traceback
instead. Usage errors (an unknown command or option, a missing argument) print click's usage
message and exit 2, as any click program does. Stage commands live in
``anchordream/commands/`` and are attached here, one line each.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from .version import __version__
from .errors import AnchorDreamError

app = typer.Typer(
    name="anchordream",
    help="Embodiment-aware robot data synthesis: expand demos, render the robot, dream the scene.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
out = Console()
err = Console(stderr=True)

#: click's usage errors, from whichever click typer runs on (newer typers vendor their own copy,
#: whose exceptions are not the ``click`` package's)
ClickException = next(c for c in typer.BadParameter.__mro__ if c.__name__ == "ClickException")

_state = {"debug": False}


def _version(value: bool) -> None:
    if value:
        print(f"anchordream {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks on errors.")] = False,
) -> None:
    _state["debug"] = debug


@app.command()
def plugins(
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")] = False,
) -> None:
    """List every plugin component: name, kind, distribution, version, status."""
    from .plugins import get_manager

    rows = get_manager().listing()
    if as_json:
        print(json.dumps(rows, indent=2))
        return
    table = Table(title="anchordream plugins")
    for col in ("kind", "name", "distribution", "version", "status", "reason"):
        table.add_column(col)
    for r in rows:
        style = {"ok": "green", "disabled": "yellow"}.get(r["status"], "red")
        reason = r["reason"] or ""
        if r["hint"]:
            reason += f" -> {r['hint']}"
        table.add_row(r["kind"], r["name"], r["distribution"] or "", r["version"] or "",
                      f"[{style}]{r['status']}[/]", escape(reason))
    out.print(table)


@app.command()
def validate(
    manifest: Annotated[Path, typer.Argument(help="Task manifest (YAML).")],
    no_plugins: Annotated[bool, typer.Option(
        "--no-plugins", help="Check schema and files only (no plugin lookups).")] = False,
) -> None:
    """Check a manifest: schema, files, plugin names and parameters, and what the backbone will take.

    Every mistake is reported, one line each: schema errors first, then plugin errors, then
    the backbone's run checks (the tiled camera frame and the window against the model).
    """
    from .config import check_run, load_manifest, validate_manifest
    from .stages.context import RunContext

    if no_plugins:
        m = load_manifest(manifest)
    else:
        m = validate_manifest(manifest)
        check_run(m, lambda: RunContext.from_manifest(m).layout.frame_shape)
    out.print(f"[green]ok[/] {manifest}: task {m.name!r}, embodiment {m.embodiment.label!r}, "
              f"{len(m.expand.operators)} operator(s), renderer {m.render.renderer!r}, "
              f"backbone {m.backbone.name!r}")


@app.command()
def schema() -> None:
    """Print the manifest's JSON Schema (for editors)."""
    from .config import manifest_schema

    print(json.dumps(manifest_schema(), indent=2))


from .commands.consistency import app as consistency_app  # noqa: E402  (command modules import lazily)
from .commands.convert import convert_checkpoint_command  # noqa: E402
from .commands.demo import demo_command  # noqa: E402
from .commands.expand import expand_command  # noqa: E402
from .commands.generate import generate  # noqa: E402
from .commands.render import render_command  # noqa: E402
from .commands.report import report_command  # noqa: E402
from .commands.synthesize import synthesize_command  # noqa: E402
from .commands.train import train_command  # noqa: E402

app.command(name="expand")(expand_command)
app.command(name="render")(render_command)
app.command(name="generate")(generate)
app.command(name="synthesize")(synthesize_command)
app.command(name="report")(report_command)
app.command(name="train")(train_command)
app.command(name="demo")(demo_command)
app.command(name="convert-checkpoint")(convert_checkpoint_command)
app.add_typer(consistency_app, name="consistency")


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app, turning user errors into ``error:`` lines and exit code 2."""
    try:
        app(args=argv, prog_name="anchordream", standalone_mode=False)
    except ClickException as exc:
        exc.show()
        return exc.exit_code
    except AnchorDreamError as exc:
        if _state["debug"]:
            raise
        for line in str(exc).splitlines():
            err.print(f"[bold red]error:[/] {escape(line)}", highlight=False, soft_wrap=True)
        return exc.exit_code
    except typer.Exit as exc:
        return exc.exit_code
    except typer.Abort:
        err.print("aborted")
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
