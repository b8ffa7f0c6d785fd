"""matc lint: every diagnostic, in a format for people or for CI."""
from __future__ import annotations

import sys

import click

from matc import api
from matc.diagnostics import Severity, exit_status
from matc.report import FORMATS
from matc.commands.common import guard_outputs, show, use_color, write_output
from matc.commands.options import INPUT_KINDS, color_option, input_kind

FAIL_ON = {"error": Severity.ERROR, "warning": Severity.WARNING, "note": Severity.NOTE, "never": None}


@click.command("lint")
@click.argument("files", nargs=-1, required=True, type=click.Path(allow_dash=True))
@click.option("-f", "--format", "fmt", type=click.Choice(list(FORMATS)), default="text", show_default=True,
              help="text: gcc style with carets; json; sarif (2.1.0); github (workflow annotations).")
@click.option("--fail-on", type=click.Choice(list(FAIL_ON)), default="error", show_default=True,
              help="Exit 1 when a finding at or above this severity is reported.")
@click.option("-o", "--output", "out", type=click.Path(dir_okay=False, allow_dash=True),
              help="Write the report here (atomically) instead of standard output.")
@click.option("--input-format", type=INPUT_KINDS, default="auto", show_default=True,
              help="How to read the inputs; auto goes by file extension and content.")
@click.option("--scene", type=click.Path(dir_okay=False),
              help="A scene file (JSON, see matc-bake(1)): keep only the outputs, sides and alternative "
                   "paths that scene renders, and check its layers and bitmaps.")
@click.option("--fix", is_flag=True, help="First apply the fixes findings carry (did-you-mean, unused bindings) "
                                        "to the .mat FILEs, in place; then report what is left.")
@click.option("--diff", "fix_diff", is_flag=True, help="Change nothing; print a unified diff of what --fix would "
                                                       "change, and exit 1 if it would change anything.")
@color_option
def command(files, fmt, fail_on, out, input_format, color, scene=None, fix=False, fix_diff=False):
    """Check material FILEs and report every finding, not just the first.

    Exit status: 0 clean, 1 findings at or above --fail-on, 2 usage or I/O
    trouble.
    """
    guard_outputs([out], [*files, scene])
    if fix or fix_diff:
        from matc.commands.lint_fix import fix_files
        changed, trouble = fix_files(files, show_diff=fix_diff, input_format=input_kind(input_format))
        show(trouble, color)
        if fix_diff or trouble:
            raise SystemExit(exit_status(trouble, findings=changed))
    res = api.lint(files, input_format=input_kind(input_format), scene=scene)
    diags = res.diagnostics
    if fmt == "text":
        text = FORMATS["text"](diags, color=use_color(color, sys.stdout) if out in (None, "-") else False)
        counts = {s: sum(1 for d in diags if d.level == s) for s in Severity}
        summary = ", ".join(f"{n} {s}{'s' if n != 1 else ''}" for s, n in
                            sorted(counts.items(), reverse=True) if n)
        click.echo(f"matc lint: {summary or 'no findings'} in {len(files)} file{'s' if len(files) != 1 else ''}",
                   err=True)
    else:
        text = FORMATS[fmt](diags)
    write_output(out, text)
    raise SystemExit(res.exit_status(fail_on=FAIL_ON[fail_on]))
