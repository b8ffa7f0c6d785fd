"""matc pull: the live material nodes of a Verse server as matc source."""
from __future__ import annotations

from pathlib import Path

import click

from matc.commands.common import show
from matc.commands.options import color_option
from matc.commands.verse_common import open_session, server_options


@click.command("pull")
@server_options
@click.option("--node", "node_names", multiple=True, help="A material node to pull, by name (repeatable).")
@click.option("--all", "pull_all", is_flag=True, help="Pull every material node on the server.")
@click.option("-o", "--output-dir", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Write NAME.mat here (created if missing), one file per node, atomically.")
@color_option
def command(server, timeout, node_names, pull_all, out_dir, color):
    """Read material nodes from the Verse server and write each as matc
    source through the decompiler (see matc-import(1) for what it can and
    cannot write).  File names are the node names made into language names;
    nothing is written outside DIR.

    Exit status: 0 written, 1 a node holds what matc cannot represent (what
    can be written is, approximated, with the reason), 2 usage, no server or
    a node that does not exist.
    """
    if bool(node_names) == pull_all:
        raise click.UsageError("give --node NAME (repeatable) or --all")
    from matc.backends.decompile import decompile, ident
    from matc.diagnostics import exit_status
    from matc.ir.fragments import Material
    from matc.system.atomic import signals_raise, write_atomic
    from matc.verse.session import no_such_node
    directory = Path(out_dir)
    diags = []
    with signals_raise(), open_session(server, timeout) as session:
        nodes = session.index()
        by_name = {}
        for node_id in sorted(nodes):
            by_name.setdefault(nodes[node_id].name, nodes[node_id])
        wanted = list(by_name.values()) if pull_all else []
        for name in node_names:
            if name not in by_name:
                raise no_such_node(server, name)
            wanted.append(by_name[name])
        for node in wanted:
            session.subscribe(node)         # a listed node: what the listing kept, read once
        session.release(wanted)
        session.wait(session.settled, "reading the nodes")
        diags += session.diagnostics
        texts, taken = [], set()
        for node in wanted:
            m = Material(node.name, {f: node.fragments[f] for f in sorted(node.fragments)})
            got = decompile([m], title=f"pulled from Verse server {server[0]}:{server[1]}, node {node.node_id}")
            diags += got.diagnostics
            stem, n = ident(node.name), 1
            while stem.lower() in taken:
                n += 1
                stem = f"{ident(node.name)}_{n}"
            taken.add(stem.lower())
            texts.append((stem + ".mat", got.text))
    show(diags, color)
    directory.mkdir(parents=True, exist_ok=True)
    for file_name, text in texts:
        target = directory / file_name      # a language name: no separator, no "..", so inside DIR
        write_atomic(str(target), text.encode("utf-8"))
        click.echo(f"{target}")
    raise SystemExit(exit_status(diags))
