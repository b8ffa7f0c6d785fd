"""matc push: compile materials and send them to a live Verse server."""
from __future__ import annotations

import json
import time

import click

from matc.commands.common import show
from matc.commands.options import color_option
from matc.commands.verse_common import compile_materials, open_session, server_options


@click.command("push")
@click.argument("files", nargs=-1, required=True, type=click.Path(allow_dash=True))
@server_options
@click.option("--node", "node_name", help="The node's name on the server (one material only; default: the "
                                          "material's name).")
@click.option("--dry-run", is_flag=True, help="Print the commands that would create each node; connect to nothing.")
@click.option("-f", "--format", "fmt", type=click.Choice(["text", "json"]), default="text", show_default=True,
              help="json: node ids, fragment and command counts, timings.")
@click.option("-v", "--verbose", is_flag=True, help="Also print the datagram counts.")
@color_option
def command(files, server, timeout, node_name, dry_run, fmt, verbose, color):
    """Push the materials of FILEs to the Verse server: for each, find the
    material node of its name or create one, send its fragments, read the
    node back and compare it bit for bit with the compiled graph.

    Exit status: 0 every node holds exactly its material, 1 the input has
    errors (nothing is sent), 2 usage, no server, refused or a read-back that
    disagrees (see matc-push(1)).
    """
    from matc.diagnostics import exit_status
    program, diags = compile_materials(files, color)
    if program is None:
        raise SystemExit(exit_status(diags))
    materials = list(program.materials)
    if node_name is not None and len(materials) != 1:
        raise click.UsageError(f"--node names one node, but the input has {len(materials)} materials")
    names = [node_name if node_name is not None else m.name for m in materials]
    if dry_run:
        _dry_run(materials, names)
        raise SystemExit(exit_status(diags))
    from matc.system.atomic import signals_raise
    report = {"server": f"{server[0]}:{server[1]}", "materials": []}
    with signals_raise():
        t0 = time.monotonic()
        with open_session(server, timeout) as session:
            try:
                _push(session, materials, names, report, t0)
            finally:
                show(session.diagnostics, color)     # what the server sent that could not be read, also on failure
                diags = list(diags) + list(session.diagnostics)
    if fmt == "json":
        click.echo(json.dumps(report, indent=2, sort_keys=True))
    else:
        for r in report["materials"]:
            click.echo(f"{r['node']}: node {r['node_id']}{' (new)' if r['created'] else ''}, "
                       f"{r['fragments']} fragments, {r['commands']} commands, read back identical "
                       f"({r['seconds'] * 1000:.1f} ms)")
        if verbose:
            d = report["datagrams"]
            click.echo(f"connect {report['connect_seconds'] * 1000:.0f} ms; {d['sent']} datagrams sent "
                       f"({d['resent']} re-sent), {d['received']} received", err=True)
    raise SystemExit(exit_status(diags))


def _push(session, materials, names, report, t0) -> None:
    from matc.verse import sync
    report["connect_seconds"] = round(time.monotonic() - t0, 4)
    found, missing = session.open_nodes(names)
    work = [(found[name], sync.place(m, found[name].node_id, found[name].slots,
                                          held_fragments=found[name].fragments)) for m, name in zip(materials, names)]
    for m, name, got in zip(materials, names, sync.push_all(session, work)):
        report["materials"].append({
            "material": m.name, "node": name, "node_id": got.node_id, "created": name in missing,
            "fragments": got.fragments, "commands": got.sent, "rounds": got.rounds,
            "seconds": round(got.seconds, 4), "read_back": "identical"})
    st = session.transport.stats
    report["seconds"] = round(time.monotonic() - t0, 4)
    report["datagrams"] = {"sent": st.datagrams_out, "received": st.datagrams_in, "resent": st.resent,
                           "naks_received": st.naks_in, "gaps": st.gaps_in}
    report["command_bytes"] = st.command_bytes_out


def _dry_run(materials, names) -> None:
    from matc.backends.wire import format_commands, material_commands
    for m, name in zip(materials, names):
        click.echo(f"# {name}: node_create (material) and node_name_set {name!r} if no node has that name; "
                   "node id 0 below stands for the id the server gives")
        click.echo(format_commands(material_commands(m, 0)), nl=False)
