"""matc lint: every diagnostic, in a format for people or for CI."""
from __future__ import annotations

import sys

import click

from matc import api
from matc.diagnostics import Severity, exit_status
from matc.display import display_path
from matc.project.config import Overrides
from matc.report import FORMATS
from matc.commands.common import guard_outputs, show, use_color, write_output
from matc.commands.options import INPUT_KINDS, approx_error_option, color_option, input_kind

FAIL_ON = ("error", "warning", "note", "never")


def _selectors(ctx, param, values):
    """Comma-separated codes or prefixes, repeatable: a tuple, or None when
    the option was not given."""
    if not values:
        return None
    from matc.project.config import selector_problem
    got = tuple(s.strip() for v in values for s in v.split(",") if s.strip())
    for s in got:
        problem = selector_problem(s)
        if problem:
            raise click.BadParameter(problem, ctx, param)
    return got


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'s' if n != 1 else ''}"


def _statistics(diags) -> str:
    """One line per code, most frequent first: count, code, rule name."""
    counts: dict[str, int] = {}
    for d in diags:
        counts[d.code] = counts.get(d.code, 0) + 1
    rows = sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))
    width = max((len(str(n)) for _, n in rows), default=1)
    from matc.diagnostics import CODES
    return "".join(f"{n:>{width}}\t{code}\t{CODES[code].name}\n" for code, n in rows)


@click.command("lint")
@click.argument("files", nargs=-1, required=True, type=click.Path(allow_dash=True))
@click.option("-f", "--format", "fmt", type=click.Choice(list(FORMATS)), default="text", show_default=True,
              help="text: gcc style with carets; json; sarif (2.1.0); github (workflow annotations).")
@click.option("--fail-on", type=click.Choice(FAIL_ON),
              help="Exit 1 when a finding at or above this severity is reported  [default: the "
                   "configuration's fail-on, else error].")
@click.option("--select", multiple=True, callback=_selectors, metavar="CODES",
              help="Report only these warnings and notes (codes or prefixes, comma-separated: W4,N704; ALL); "
                   "replaces the configuration's select.  Errors are always reported.")
@click.option("--ignore", multiple=True, callback=_selectors, metavar="CODES",
              help="Do not report these warnings and notes; adds to the configuration's ignore.")
@click.option("--exclude", multiple=True, metavar="GLOB",
              help="Skip files and directories matching GLOB when walking a directory (repeatable); adds to "
                   "the configuration's extend-exclude.")
@click.option("--config", "config_file", type=click.Path(dir_okay=False),
              help="Use this configuration file (pyproject.toml or matc.toml) for every input, instead of "
                   "the closest one to each.")
@click.option("--isolated", is_flag=True, help="Read no configuration file.")
@click.option("--statistics", is_flag=True, help="Print how many findings of each code, instead of each finding.")
@click.option("--no-cache", is_flag=True, help="Neither read nor write the lint cache (in the user's cache directory).")
@click.option("-o", "--output", "out", type=click.Path(dir_okay=False, allow_dash=True),
              help="Write the report here (atomically) instead of standard output.")
@click.option("--input-format", type=INPUT_KINDS, default="auto", show_default=True,
              help="How to read the inputs; auto goes by file extension and content.")
@click.option("--scene", type=click.Path(dir_okay=False),
              help="A scene file (JSON, see matc-bake(1)): keep only the outputs, sides and alternative "
                   "paths that scene renders, check its layers and bitmaps, and take value ranges from its "
                   "lights, environment and declared layer ranges.")
@click.option("--fix", is_flag=True, help="First apply the fixes findings carry (did-you-mean, unused bindings) "
                                        "to the matc source FILEs and those in a directory, in place, with "
                                        "the report's settings; then report what is left.")
@click.option("--diff", "fix_diff", is_flag=True, help="Change nothing; print a unified diff of what --fix would "
                                                       "change, and exit 1 if it would change anything.")
@color_option
@approx_error_option
def command(files, fmt, fail_on, select, ignore, exclude, config_file, isolated, statistics, no_cache, out,
            input_format, color, scene=None, fix=False, fix_diff=False, approx_error=None):
    """Check material FILEs and report every finding, not just the first.  A
    directory is walked for .mat, .vml, .json and .bin files.  Settings come
    from the pyproject.toml ([tool.matc]) or matc.toml closest to each file
    (not to the current directory), then flags.

    Exit status: 0 clean, 1 findings at or above --fail-on, 2 usage, I/O or
    configuration trouble.
    """
    if statistics and fmt != "text":
        raise click.UsageError("--statistics prints text; it cannot be combined with --format " + fmt)
    if config_file and isolated:
        raise click.UsageError("--config and --isolated contradict each other")
    guard_outputs([out], [*files, scene])
    # One set of settings for the fixes and the report: each file's own configuration, then these flags.
    overrides = Overrides(config=config_file, isolated=isolated, select=select, ignore=ignore or (),
                          fail_on=fail_on, exclude=tuple(exclude), approx_error=approx_error)
    if fix or fix_diff:
        from matc.commands.lint_fix import fix_files
        changed, trouble = fix_files(files, show_diff=fix_diff, input_format=input_kind(input_format),
                                     overrides=overrides)
        show(trouble, color)
        if fix_diff or trouble:
            raise SystemExit(exit_status(trouble, findings=changed))
    res = api.lint(files, input_format=input_kind(input_format), scene=scene, overrides=overrides,
                   cache=not no_cache)
    diags = res.diagnostics
    if statistics:
        text = _statistics(diags)
    elif fmt == "text":
        text = FORMATS["text"](diags, color=use_color(color, sys.stdout) if out in (None, "-") else False)
    else:
        text = FORMATS[fmt](diags)
    write_output(out, text)
    if res.files == 0 and not diags:       # (with diagnostics: a configuration or directory stopped it)
        click.echo("matc lint: warning: no .mat, .vml, .json or .bin file found in "
                   + ", ".join(display_path(f) for f in files), err=True)
    if fmt == "text":
        # After the report: on a terminal it is the last thing read, as ruff and gcc end.
        counts = {s: sum(1 for d in diags if d.level == s) for s in Severity}
        summary = ", ".join(_plural(n, str(s)) for s, n in sorted(counts.items(), reverse=True) if n)
        click.echo(f"matc lint: {summary or 'no findings'} in {_plural(res.files, 'file')}", err=True)
    raise SystemExit(res.exit_status())
