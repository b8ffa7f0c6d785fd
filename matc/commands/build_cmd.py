"""matc build: bake every target of a manifest that is out of date."""
from __future__ import annotations

import sys

import click

from matc.build import WORKER_WAIT_S
from matc.commands.common import show
from matc.commands.options import color_option
from matc.display import display, display_path


@click.command("build")
@click.argument("manifest", required=False, default="matc.toml", type=click.Path(dir_okay=False))
@click.option("-n", "--dry-run", is_flag=True, help="List what would be made and why; make nothing.")
@click.option("--force", is_flag=True, help="Remake every target, up to date or not.")
@click.option("-j", "--jobs", type=click.IntRange(1, 1024), help="Worker processes (default: every core).")
@click.option("--scheduler", metavar="tcp://HOST:PORT",
              help="Run on this Dask scheduler instead of local processes (needs matc[dask]).")
@click.option("--worker-wait", type=click.FloatRange(0, 1e6), default=WORKER_WAIT_S, show_default=True,
              metavar="SECONDS",
              help="With --scheduler: how long to wait while the cluster has no worker before giving up (exit 2).")
@click.option("--allow-output-dir", "allow_output_dirs", multiple=True, metavar="DIR",
              type=click.Path(file_okay=False),
              help="Also let outputs and the record be written under DIR (by default they must lie "
                   "inside the manifest's folder, links resolved). Repeatable.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar, no list of what was made.")
@color_option
def command(manifest, dry_run, force, jobs, scheduler, worker_wait, allow_output_dirs, quiet, color):
    """Bake every target of MANIFEST (default matc.toml: its [build] table;
    or a pyproject.toml's [tool.matc.build]) whose output is missing or whose
    inputs, settings or matc version changed since it was made, as recorded
    in the build record.  A target is anything matc bake makes: a map (an
    output label, albedo, normal, height, reflection), a texture set
    (set = true), a glTF or MaterialX package (gltf, mtlx).  Failing targets
    do not stop the others.

    Exit status: 0 everything is up to date, 1 a target failed, 2 a bad
    manifest, usage or I/O trouble.
    """
    from matc.build.local import Progress
    from matc.build.plan import build
    bar = None

    def on_plan(planned):
        nonlocal bar
        if dry_run:
            for t, why in planned:
                click.echo(f"{display_path(t.out)}: {display(why)}")
            return
        bar = Progress(len(planned), enabled=None if not quiet else False)

    def on_made(made):
        if bar is not None:
            bar(made)

    def on_note(line):
        if bar is not None:
            bar.clear()
        click.echo(f"matc build: {line}", err=True)

    try:
        res = build(manifest, force=force, dry_run=dry_run, jobs=jobs, scheduler=scheduler,
                    on_made=on_made, on_plan=on_plan, allow_output_dirs=allow_output_dirs, on_note=on_note,
                    worker_wait=worker_wait)
    finally:
        if bar is not None:
            bar.end()
    show(res.diagnostics, color)
    shown = set()
    for m in res.failed:            # maps of one broken source fail alike: say it once
        if m.report not in shown:
            shown.add(m.report)
            sys.stderr.write(m.report)
    if not dry_run and not res.diagnostics:
        made = len(res.made) - len(res.failed)
        summary = f"matc build: {made} made, {len(res.fresh)} up to date"
        if res.failed:
            summary += f", {len(res.failed)} failed: " + ", ".join(display_path(m.out) for m in res.failed)
        if not quiet or res.failed:
            click.echo(summary, err=True)
    raise SystemExit(res.exit_status())
