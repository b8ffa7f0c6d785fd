"""matc watch: push a material, then on every save send only the difference."""
from __future__ import annotations

import time

import click

from matc.commands.common import show
from matc.commands.options import color_option
from matc.commands.verse_common import compile_materials, open_session, server_options


@click.command("watch")
@click.argument("file", type=click.Path(dir_okay=False))
@server_options
@click.option("--node", "node_name", help="The node's name on the server (one material only).")
@click.option("--force", is_flag=True, help="When another client changes one of the node's fragments, "
                                            "send matc's back at once (default: keep theirs and warn).")
@click.option("-v", "--verbose", is_flag=True, help="Print what each save sent: commands, and how long until "
                                                    "the server's echo agreed.")
@color_option
def command(file, server, timeout, node_name, force, verbose, color):
    """Push the materials of FILE to the Verse server, then watch FILE: on
    each save recompile and send only what changed (an unchanged fragment
    keeps its id, a changed one is one m_fragment_create on its id, removed
    ones are destroyed, new ones take free ids).  A save with errors leaves
    the server's material as it was.  Edits by other clients are kept, with a
    warning (W944), unless --force.  A lost server is reconnected to, and
    what it lacks sent again.  Stops on SIGINT or SIGTERM (exit 128 + n)
    after sending connect_terminate.

    Exit status: 1 the first compile has errors, 2 usage or no server.
    """
    from matc.system.atomic import signals_raise
    from matc.diagnostics import exit_status
    program, diags = compile_materials([file], color)
    if program is None:
        raise SystemExit(exit_status(diags))
    if node_name is not None and len(program.materials) != 1:
        raise click.UsageError(f"--node names one node, but {file} has {len(program.materials)} materials")
    with signals_raise():
        _Watcher(file, server, timeout, node_name, force, verbose, color).run(program)


class _Watcher:
    def __init__(self, file, server, timeout, node_name, force, verbose, color):
        self.file, self.server, self.timeout = file, server, timeout
        self.node_name, self.force, self.verbose, self.color = node_name, force, verbose, color
        self.session = None
        self.layouts = {}           # node name -> sync.Layout last sent
        self.materials = {}         # node name -> Material last compiled without errors

    def say(self, text: str) -> None:
        click.echo(f"matc watch: {text}", err=True)

    def run(self, program) -> None:
        from matc.system.file_watch import FileWatch
        self._adopt(program)
        # watched from before the first push, so a save during it is not missed
        self.watch = FileWatch(self.file)
        try:
            self._connect()
            while True:
                self._turn()
                if self.watch.changed():
                    self._saved(time.monotonic())
        finally:
            self.watch.close()
            if self.session is not None:
                self.session.close("matc watch: stopped")

    def _adopt(self, program) -> None:
        self.materials = {(self.node_name or m.name): m for m in program.materials}

    # ------------------------------------------------------------------ the session

    def _connect(self) -> None:
        """Connect, find or create the nodes, and send what they lack."""
        from matc.verse import sync
        self.session = s = open_session(self.server, self.timeout)
        found, _ = s.open_nodes(list(self.materials))
        work = []
        for name, m in self.materials.items():
            node = found[name]
            prev = self.layouts.get(name)
            self.layouts[name] = sync.place(m, node.node_id, node.slots, prev, held_fragments=node.fragments)
            work.append((node, self.layouts[name]))
        results = sync.push_all(s, work)
        self.nodes = found
        for node in found.values():
            node.foreign.clear()
        show(s.diagnostics, self.color)
        s.diagnostics.clear()
        for (node, layout), r in zip(work, results):
            self.say(f"{node.name}: node {node.node_id}, {r.fragments} fragments, {r.sent} commands, read back "
                     "identical; watching for saves")

    def _turn(self) -> None:
        from matc.verse.transport import VerseError
        try:
            # a save wakes the wait at once where the system tells of it
            self.session.pump(self.watch.interval, self.watch.fileno())
            self._foreign()
        except VerseError as e:
            self._reconnect(e)
        if self.session.diagnostics:            # what the server sent that could not be read, as it comes
            show(self.session.diagnostics, self.color)
            self.session.diagnostics.clear()

    def _reconnect(self, why) -> None:
        from matc.verse.transport import VerseError
        self.say(f"{why}; reconnecting")
        self.session.close("matc watch: reconnecting")
        self.session = None
        while True:
            try:
                self._connect()
                self.say("reconnected; the nodes hold the material again")
                return
            except VerseError as e:
                if self.session is not None:
                    self.session.close()
                    self.session = None
                self.say(f"{e}; trying again in 1 s")
                time.sleep(1.0)

    def _foreign(self) -> None:
        from matc.verse.session import foreign_edit
        for name, node in self.nodes.items():
            if not node.foreign:
                continue
            changed = sorted(node.foreign)
            node.foreign.clear()
            layout = self.layouts[name]
            if self.force:
                for fid in changed:
                    self.session.send_fragment(node, fid, layout.slots.get(fid), layout.fragments.get(fid))
                what = "sent matc's fragments back (--force)"
            else:
                what = "keeping theirs (--force would send matc's back)"
            show([foreign_edit(node, changed, what)], self.color)

    # ------------------------------------------------------------------ a save

    def _saved(self, seen: float) -> None:
        from matc.verse import sync
        from matc.verse.transport import VerseError
        from matc.system.run_state import forget_files
        cpu = time.process_time()
        forget_files()          # the whole watch is one run: what it imports may have changed too
        program, diags = compile_materials([self.file], self.color)
        if program is None:
            names = ", ".join(self.materials)
            self.say(f"{self.file} has errors; the server keeps {names} as it was")
            return
        if not program.materials:
            # An editor's save caught half-way (an empty file) is not a request to empty the nodes.
            self.say(f"{self.file} has no material now; the server keeps {', '.join(self.materials)} as it was")
            return
        self._adopt(program)
        unknown = [n for n in self.materials if n not in self.layouts]
        if unknown:
            self.say(f"new material{'s' if len(unknown) > 1 else ''} {', '.join(unknown)}: pushing")
            self._connect_new(unknown)
        for name, m in self.materials.items():
            node = self.nodes[name]
            prev = self.layouts[name]
            layout = sync.place(m, node.node_id, prev.slots, prev)
            create, destroy = sync.differences(layout, prev.slots)
            for fid in create:
                self.session.send_fragment(node, fid, layout.slots[fid], layout.fragments[fid])
            for fid in destroy:
                self.session.send_fragment(node, fid, None)
            self.layouts[name] = layout
            try:
                self.session.pump(0)
                agreed = self._echoed(node, layout, create + destroy)
            except VerseError as e:
                self._reconnect(e)
                continue
            if self.verbose:
                # the CPU time beside the wall time: on a loaded machine the gap is time spent waiting for a core
                echo = (f"echo after {(agreed - seen) * 1000:.1f} ms ({(time.process_time() - cpu) * 1000:.1f} ms "
                        "of CPU)" if agreed else "no echo yet")
                self.say(f"{name}: save sent {len(create) + len(destroy)} command"
                         f"{'s' if len(create) + len(destroy) != 1 else ''} ({len(create)} m_fragment_create, "
                         f"{len(destroy)} m_fragment_destroy), {echo}")

    def _connect_new(self, names) -> None:
        from matc.verse import sync
        found, _ = self.session.open_nodes(names)
        for n, node in found.items():
            self.nodes[n] = node
            # what the node holds stands for the last push: the save sends the difference
            self.layouts[n] = sync.Layout(node.node_id, dict(node.slots))

    def _echoed(self, node, layout, fids, limit: float = 2.0):
        """When the server's echo of ``fids`` agreed with ``layout`` (None if not within ``limit`` s)."""
        deadline = time.monotonic() + limit
        while True:
            if all(node.slots.get(f) == layout.slots.get(f) for f in fids):
                return time.monotonic()
            if time.monotonic() > deadline:
                return None
            self.session.pump(0.002)

