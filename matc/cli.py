"""The ``matc`` command: a thin click layer over the library API (matc.api).

Subcommands live one per module in matc/commands/ and are imported only when
used, so ``matc lint`` never pays for the imports of ``matc bake``.

Exit codes (every command): 0 success; 1 the input has errors (or, for lint,
findings at or above --fail-on); 2 usage errors, unreadable/unwritable files
(standard output included) and internal errors; 128 + n when signal n
(SIGHUP, SIGINT, SIGTERM) stopped a write (see matc.system.atomic).
"""
from __future__ import annotations

import contextlib
import importlib
import importlib.util
import os
import sys

import click

from matc.version import __version__

EXIT_OK, EXIT_FINDINGS, EXIT_TROUBLE = 0, 1, 2

#: command name -> module in matc.commands (each defines ``command``)
COMMANDS = {
    "compile": "compile_cmd",
    "lint": "lint_cmd",
    "bake": "bake_cmd",
    "preview": "preview_cmd",
    "bench": "bench_cmd",
    "import": "import_cmd",
    "fmt": "fmt_cmd",
    "build": "build_cmd",
    "lsp": "lsp_cmd",
    "push": "push_cmd",
    "watch": "watch_cmd",
    "pull": "pull_cmd",
}


class LazyGroup(click.Group):
    def list_commands(self, ctx):
        return [n for n in COMMANDS if self._spec(n)]

    @staticmethod
    def _spec(name):
        return importlib.util.find_spec(f"matc.commands.{COMMANDS[name]}") is not None

    def get_command(self, ctx, name):
        if name not in COMMANDS or not self._spec(name):
            return None
        return importlib.import_module(f"matc.commands.{COMMANDS[name]}").command


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="matc")
def cli():
    """matc: compile, check and bake Verse material fragment graphs.

    Materials are written in the matc language (see matc-language(7)) and
    compiled to Verse protocol bytes, JSON, GLSL or baked textures.

    Exit status: 0 success, 1 errors in the input (lint: findings at or above
    --fail-on), 2 usage, I/O or internal trouble.
    """


def main(argv=None):
    from matc.system import collector, streams
    from matc.system.run_state import run_scope
    if argv is None:            # the process is matc: not a caller's in-process run
        collector.tune()
    streams.setup()
    with run_scope():           # the run's texts and inputs end with it, in-process runs too
        rc = _run(argv)
    try:
        streams.flush_stdout()
    except BrokenPipeError:
        streams.silence_stdout()
    except OSError as e:
        streams.silence_stdout()
        _error(f"cannot write standard output: {e.strerror or e}")
        rc = EXIT_TROUBLE
    if rc > 128 and argv is None:
        # Interrupted (128 + the signal), as the program rather than called
        # in-process: the temporary file is already removed, so end now.
        # Exiting normally would wait for worker threads to finish the rest
        # of a bake and let OpenImageIO's binding print "leaked instances".
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        os._exit(rc)
    sys.exit(rc)


def _error(message: str, code: str = "E900") -> None:
    """A one-line diagnostic without a location, as matc.report writes them."""
    from matc.display import display
    click.echo(f"matc: error: {display(message, limit=None)} [{code}]", err=True)


def _memory_limit() -> str:
    """' (this process may use N MiB: RLIMIT_AS)' where an address-space limit
    is set; '' otherwise, and where there is no resource module (Windows)."""
    try:
        import resource
        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
    except (ImportError, AttributeError, OSError, ValueError):
        return ""
    return "" if soft in (resource.RLIM_INFINITY, -1) else f" (this process may use {soft >> 20} MiB: RLIMIT_AS)"


def _interrupted(signum: int) -> int:
    from matc.system.atomic import Interrupted
    e = Interrupted(signum)
    click.echo(f"matc: interrupted by {e.name}; no output was left half-written", err=True)
    return e.exit_status


def _run(argv) -> int:
    """The command's exit status; whatever it raised, reported in one line."""
    import signal
    from matc.system import streams
    from matc.system.atomic import Interrupted
    from matc.diagnostics import MatcError
    if argv is not None and any("\0" in os.fsdecode(a) for a in argv):
        # Only a caller in-process can pass one (a real argv cannot hold NUL); no
        # path or option can, and os.stat would raise inside click.
        _error("an argument holds a NUL character, which no file name or option can hold", "E901")
        return EXIT_TROUBLE
    try:
        rc = cli.main(args=argv, prog_name="matc", standalone_mode=False)
    except SystemExit as e:
        rc = e.code if isinstance(e.code, int) or e.code is None else EXIT_TROUBLE
    except click.exceptions.Exit as e:
        rc = e.exit_code
    except click.ClickException as e:
        e.show()
        rc = EXIT_TROUBLE
    except Interrupted as e:
        rc = _interrupted(e.signum)
    except (click.exceptions.Abort, KeyboardInterrupt) as e:
        cause = e.__cause__ or e.__context__
        rc = _interrupted(cause.signum if isinstance(cause, Interrupted) else signal.SIGINT)
    except MatcError as e:
        from matc.commands.common import show
        from matc.diagnostics import exit_status
        show(list(e.diagnostics))
        rc = exit_status(e.diagnostics) or EXIT_TROUBLE     # it stopped the run: never success
    except BrokenPipeError:
        # The reader went away (matc ... | head): not an error worth a message.
        streams.silence_stdout()
        rc = EXIT_OK
    except OSError as e:
        if os.environ.get("MATC_DEBUG"):
            raise
        # Files are read and written with their own diagnostics: what is left is a standard stream.
        if e.filename is None:
            streams.silence_stdout()
            _error(f"cannot write standard output: {e.strerror or e}")
        else:
            from matc.display import display_path
            _error(f"{display_path(e.filename)}: {e.strerror or e}")
        rc = EXIT_TROUBLE
    except MemoryError:
        if os.environ.get("MATC_DEBUG"):
            raise
        # what scales with a size is streamed or refused up front (matc.limits); this is the rest
        _error(f"out of memory{_memory_limit()}: what each size needs is in matc-bake(1) and matc-preview(1)",
               "E901")
        rc = EXIT_TROUBLE
    except Exception as e:  # never a traceback, unless asked for
        if os.environ.get("MATC_DEBUG"):
            raise
        from matc.display import display
        click.echo(f"matc: internal error: {type(e).__name__}: {display(str(e))} "
                   "(set MATC_DEBUG=1 for a traceback)", err=True)
        rc = EXIT_TROUBLE
    return rc if isinstance(rc, int) else EXIT_OK
