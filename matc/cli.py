"""The ``matc`` command: a thin click layer over matc.compiler and friends.

Subcommands live one per module in matc/commands/ and are imported only when
used, so ``matc lint`` never pays for the imports of ``matc bake``.

Exit codes (every command): 0 success; 1 the input has errors (or, for lint,
findings at or above --fail-on); 2 usage errors, unreadable/unwritable files
and internal errors.
"""
from __future__ import annotations

import importlib
import importlib.util
import os
import sys

import click

from . import __version__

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
    try:
        rc = cli.main(args=argv, prog_name="matc", standalone_mode=False)
    except click.exceptions.Exit as e:
        rc = e.exit_code
    except click.ClickException as e:
        e.show()
        rc = EXIT_TROUBLE
    except click.exceptions.Abort:
        click.echo("matc: interrupted", err=True)
        rc = EXIT_TROUBLE
    except KeyboardInterrupt:
        click.echo("matc: interrupted", err=True)
        rc = EXIT_TROUBLE
    except BrokenPipeError:
        # The reader went away (matc ... | head): not an error worth a message.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        rc = EXIT_OK
    except Exception as e:  # never a traceback, unless asked for
        if os.environ.get("MATC_DEBUG"):
            raise
        click.echo(f"matc: internal error: {type(e).__name__}: {e} (set MATC_DEBUG=1 for a traceback)",
                   err=True)
        rc = EXIT_TROUBLE
    sys.exit(rc if isinstance(rc, int) else EXIT_OK)
