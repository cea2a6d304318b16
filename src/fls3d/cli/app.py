"""The ``fls3d`` command line: a thin typer app.

Each command lives in its own module and imports its heavy dependencies (the simulator, OpenCV, matplotlib,
joblib) inside the command function, so ``fls3d --help`` stays fast. Any :class:`~fls3d.errors.Fls3dError`
becomes a one-line message on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import sys
from typing import Annotated

import typer

from fls3d.cli import (
    calibrate,
    denoise,
    evaluate,
    export,
    extract,
    fuse,
    info,
    overlay,
    report,
    segment,
    simulate,
    targets,
)
from fls3d.cli._options import forget_interruption, interruption_reported
from fls3d.errors import Fls3dError

__all__ = ["app", "main"]

app = typer.Typer(
    name="fls3d",
    help="Calibrate a forward-looking sonar against a 3D sonar, and denoise 3D-sonar clouds with the FLS image.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _show_version(value: bool) -> None:
    if value:
        from fls3d import __version__

        typer.echo(f"fls3d {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option("--version", is_eager=True, callback=_show_version, help="Print the version and exit."),
    ] = False,
) -> None:
    """Calibrate a forward-looking sonar against a 3D sonar, and denoise 3D-sonar clouds with the FLS image."""


app.command("simulate")(simulate.simulate)
app.command("calibrate")(calibrate.calibrate)
app.command("info")(info.info)
app.command("overlay")(overlay.overlay)
app.command("extract")(extract.extract)
app.command("export")(export.export)
app.command("denoise")(denoise.denoise)
app.command("evaluate")(evaluate.evaluate)
app.command("report")(report.report)
app.command("targets")(targets.targets)
app.command("fuse")(fuse.fuse)
app.add_typer(segment.app, name="segment")


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; return the exit code (0 success, 1 failure of the job or a ``fail`` verdict, 2 bad input,
    130 interrupted)."""
    forget_interruption()
    try:
        code = app(args=argv, standalone_mode=False)
    except Fls3dError as error:
        typer.secho(f"error: {error}", fg=typer.colors.RED, err=True)
        return 2
    except typer.Exit as done:
        return int(done.exit_code or 0)
    except (typer.Abort, KeyboardInterrupt):
        typer.secho("interrupted", err=True)
        return 130
    except OSError as error:  # a file system refusal the commands did not foresee: one line, not a traceback
        where = f"{error.filename}: " if error.filename else ""
        typer.secho(f"error: {where}{error.strerror or error}", fg=typer.colors.RED, err=True)
        return 2
    except typer.TyperException as error:  # usage errors: bad option values, missing arguments
        show = getattr(error, "show", None)
        if callable(show):
            show()
        else:
            typer.secho(f"error: {error}", fg=typer.colors.RED, err=True)
        return int(getattr(error, "exit_code", 2))
    # typer returns the exit code of a typer.Exit (130 for an interrupt) instead of raising it in this mode
    if code == 130 and not interruption_reported():
        typer.secho("interrupted", err=True)
    return code if isinstance(code, int) else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
