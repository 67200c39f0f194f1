"""The ``daaam`` command line and its single error boundary.

Commands are thin: check arguments, build the config, call one function of a stage's
wiring module. Heavy libraries (numpy, open3d, torch) are imported inside the commands so
that ``daaam --help`` stays fast.

The commands live in one module per group (``stages``, ``sim``, ``query``, ``evaluate``,
``config``); this module owns the ``app``, registers the groups and is the entry point.
"""

from __future__ import annotations

import os
import sys
from typing import Annotated

import typer

from daaam_cli import __version__
from daaam_cli.cli.config import config_app
from daaam_cli.cli.evaluate import eval_app
from daaam_cli.cli.models import models_app
from daaam_cli.cli.query import query_app
from daaam_cli.cli.serve import serve_app
from daaam_cli.cli.sim import sim_app
from daaam_cli.cli.stages import stages_app
from daaam_cli.cli.sweep import sweep_app

app = typer.Typer(
    name="daaam",
    help="Turn RGB-D recordings with poses into a 4D scene graph (DAAAM, CVPR 2026).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="rich",
)
# the commands live in one module per group; merged in this order, which is the order of --help
app.add_typer(stages_app)
app.add_typer(sim_app)
app.add_typer(query_app)
app.add_typer(serve_app)
app.add_typer(eval_app, name="eval", rich_help_panel="Evaluation")
app.add_typer(sweep_app)
app.add_typer(config_app, name="config", rich_help_panel="Utilities")
app.add_typer(models_app, name="models", rich_help_panel="Utilities")


def _not_built(name: str) -> None:
    from daaam_cli.errors import NotBuiltError

    raise NotBuiltError(f"'daaam {name}' is part of the design but not built in daaam {__version__} yet")


def _version(value: bool) -> None:
    if value:
        typer.echo(f"daaam {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
) -> None:
    """Turn RGB-D recordings with poses into a 4D scene graph (DAAAM, CVPR 2026)."""


# -- error boundary ---------------------------------------------------------------------------

def main(argv: list[str] | None = None) -> int:
    """Entry point. Known errors → one line on stderr and exit 2; tracebacks only with --debug."""
    from daaam_cli.errors import DaaamError

    args = list(sys.argv[1:] if argv is None else argv)
    from daaam_cli.cli import options

    options.COMMAND_LINE[:] = args
    debug = "--debug" in args or os.environ.get("DAAAM_DEBUG") == "1"
    cmd = typer.main.get_command(app)
    from daaam_cli.artifacts.lock import command_scope

    try:
        with command_scope(" ".join(["daaam", *args])):  # a run folder's lock, once taken, lasts the command
            result = cmd.main(args=args, prog_name="daaam", standalone_mode=False)
        return int(result or 0) if isinstance(result, int) else 0
    except DaaamError as exc:
        if debug:
            import traceback

            traceback.print_exc()
        return _user_error(str(exc), exc.exit_code)
    except typer.Exit as exc:
        return int(exc.exit_code or 0)
    except typer.Abort:
        return 130
    except typer.TyperException as exc:  # usage errors (typer vendors click's exceptions)
        if type(exc).__name__ == "NoArgsIsHelpError":
            ctx = getattr(exc, "ctx", None)
            if ctx is not None:
                print(ctx.get_help())
            return 0
        show = getattr(exc, "show", None)
        if show is not None:
            show()
        else:
            print(f"error: {exc}", file=sys.stderr)
        return int(getattr(exc, "exit_code", 2))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except OSError as exc:
        message = _environment_error(exc)
        if message is None:  # not the machine's doing: a bug, handled below
            return _internal_error(exc, debug)
        return _user_error(message, 2)
    except Exception as exc:  # a bug: say so, keep the traceback behind --debug and in RUN/run.log
        return _internal_error(exc, debug)


def _user_error(message: str, exit_code: int) -> int:
    """One line on stderr (the traceback goes to RUN/run.log only)."""
    from rich.text import Text

    from daaam_cli.cli.console import console
    from daaam_cli.cli.options import log_failure

    log_failure(message)
    console.print(Text.assemble(("error: ", "bold red"), message), soft_wrap=True)
    return exit_code


def _internal_error(exc: Exception, debug: bool) -> int:
    from daaam_cli.cli.options import log_failure

    log_failure(f"internal error: {type(exc).__name__}: {exc}")
    if debug:
        raise exc
    print(f"internal error: {type(exc).__name__}: {exc} (rerun with --debug for the traceback)",
          file=sys.stderr)
    return 1


def _environment_error(exc: OSError) -> str | None:
    """One line for an OSError the machine caused (a full disk, a read-only or forbidden
    folder), None for any other. The stage that hit it is marked failed; its outputs were
    written to temporary names, so nothing half-written is left for a later stage to trust."""
    import errno

    code = exc.errno
    if code is None and "No space left on device" in str(exc):  # pyarrow's IO errors carry no errno
        code = errno.ENOSPC
    if code not in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM):
        return None
    where = f" ('{exc.filename}')" if exc.filename else ""
    what = {errno.ENOSPC: "no space left on the device", errno.EDQUOT: "disk quota exceeded",
            errno.EROFS: "the file system is read-only", errno.EACCES: "permission denied",
            errno.EPERM: "operation not permitted"}[code]
    return (f"{what}{where}: free space or fix the permissions and rerun the same command "
            "(finished stages are kept and skipped)")


def entry() -> None:
    # One thread per library unless the user says otherwise: on small machines two threads of
    # OpenMP (open3d integration), OpenBLAS or torch were 4-20x slower under load. Must be set
    # before those libraries are first imported.
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    from daaam_cli.core import allocator

    allocator.tune()  # big frame buffers stay in the heap: see the module
    sys.exit(main())
