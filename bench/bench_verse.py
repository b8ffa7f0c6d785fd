"""Verse client benchmarks (run: python bench/bench_verse.py [--server HOST:PORT]).

Prints, against the test-side host (tests/verse/host.py, started here) or the
server named with --server (the reference server built from ffforks/verse,
say; credentials from $MATC_VERSE_USER/$MATC_VERSE_PASSWORD, default any):

1. connect time (the handshake, a fresh RSA-512 key pair included);
2. push of the whole stdlib after connect (nodes found or created, fragments
   sent until the server's echo agrees, then the read-back by a fresh
   subscription), compile time excluded;
3. pushes of a 10,000- and a 65,000-fragment material to new nodes: seconds
   until the echo agreed, MB/s of command bytes, and the read-back;
4. one-constant-edit latency: from the save being seen (recompile included)
   to the server's echo of the one m_fragment_create it takes.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from matc.commands.verse_common import compile_materials  # noqa: E402
from matc.ir import fragments as ir  # noqa: E402
from matc.verse import connect, sync  # noqa: E402

ONE = "material bench_edit {\n    c = rgb(%r, 0.2, 0.3)\n    output color(front: c * light())\n}\n"


def big_material(n: int, name: str) -> ir.Material:
    """n - 1 distinct colours and an output of the first (a graph of n fragments)."""
    frags = {i: ir.Color(red=i / n, green=0.5, blue=0.25) for i in range(n - 1)}
    frags[n - 1] = ir.Output(label="color", front=0, back=None)
    return ir.Material(name, frags)


def session(server):
    return connect(server[0], server[1], user=os.environ.get("MATC_VERSE_USER", "bench"),
                   password=os.environ.get("MATC_VERSE_PASSWORD", ""), timeout=10)


def nodes_for(s, names):
    return s.open_nodes(names)[0]


def run(server) -> None:
    times = []
    for _ in range(3):
        t = time.monotonic()
        s = session(server)
        times.append(time.monotonic() - t)
        s.close()
    print(f"connect: median {statistics.median(times) * 1000:.0f} ms of {len(times)} "
          f"({', '.join(f'{x * 1000:.0f}' for x in times)} ms)")

    stdlib = sorted(str(p) for p in (ROOT / "matc" / "data" / "stdlib_materials").glob("*.mat"))
    program, _ = compile_materials(stdlib)
    tag = f"{os.getpid()}_{int(time.time())}"
    with session(server) as s:
        t = time.monotonic()
        names = [f"{m.name}_{tag}" for m in program.materials]
        found = nodes_for(s, names)
        work = [(found[n], sync.place(m, found[n].node_id, found[n].slots)) for n, m in zip(names, program.materials)]
        res = sync.push_all(s, work)
        frags = sum(r.fragments for r in res)
        print(f"stdlib push: {len(names)} materials, {frags} fragments: {(time.monotonic() - t) * 1000:.0f} ms "
              "after connect (nodes created, echo agreed, read back)")

        for n in (10_000, 65_000):
            m = big_material(n, f"big{n}_{tag}")
            node = nodes_for(s, [m.name])[m.name]
            layout = sync.place(m, node.node_id, node.slots)
            nbytes = sum(len(c) for c in layout.slots.values())
            t, cpu = time.monotonic(), time.process_time()
            sync.push(s, node, layout, verify=False, limit=60)
            dt, cpu = time.monotonic() - t, time.process_time() - cpu
            t = time.monotonic()
            tries = 0
            while node.slots != layout.slots and tries < 3 or tries == 0:
                tries += 1          # a dump that pauses longer than the quiet time ends a read-back early
                s.read_back([node], lambda: node.slots == layout.slots, 60)
            rb = time.monotonic() - t
            if node.slots != layout.slots:
                create, destroy = sync.differences(layout, node.slots)
                print(f"  read-back disagrees: {len(create)} missing or different, {len(destroy)} extra; "
                      f"{s.transport.stats}")
            print(f"{n:,}-fragment push: {dt * 1000:.0f} ms until the echo agreed, {nbytes / 1e6:.2f} MB of "
                  f"commands = {nbytes / dt / 1e6:.1f} MB/s ({cpu * 1000:.0f} ms of this process's CPU: "
                  f"{nbytes / max(cpu, 1e-9) / 1e6:.1f} MB/s); read back in {rb * 1000:.0f} ms ({tries} "
                  f"subscription{'s' if tries > 1 else ''})")

        with tempfile.TemporaryDirectory() as d:
            f = Path(d) / "edit.mat"
            f.write_text(ONE % 0.1)
            prog, _ = compile_materials([str(f)])
            m = prog.materials[0]
            node = nodes_for(s, [f"edit_{tag}"])[f"edit_{tag}"]
            layout = sync.place(m, node.node_id, node.slots)
            sync.push(s, node, layout)
            lat, counts = [], []
            for k in range(10):
                f.write_text(ONE % (0.2 + k / 100))
                t = time.monotonic()
                prog, _ = compile_materials([str(f)])
                new = sync.place(prog.materials[0], node.node_id, layout.slots, layout)
                create, destroy = sync.differences(new, layout.slots)
                for fid in create:
                    s.send_fragment(node, fid, new.slots[fid], new.fragments[fid])
                for fid in destroy:
                    s.send_fragment(node, fid, None)
                s.wait(lambda: all(node.slots.get(x) == new.slots.get(x) for x in create + destroy), "edit echo")
                lat.append(time.monotonic() - t)
                counts.append(len(create) + len(destroy))
                layout = new
            print(f"one-constant edit: {counts[0]} command{'s' if counts[0] != 1 else ''} each; save seen -> "
                  f"echo: median {statistics.median(lat) * 1000:.1f} ms, max {max(lat) * 1000:.1f} ms "
                  "(recompile included)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--server", help="HOST:PORT of a running Verse server (default: start the test host)")
    args = ap.parse_args()
    if args.server:
        host, _, port = args.server.rpartition(":")
        print(f"server: {args.server}")
        run((host, int(port)))
        return
    from verse.host import VerseHost
    with VerseHost() as h:
        print(f"server: the test host (tests/verse/host.py) at {h.server}")
        run(h.address)


if __name__ == "__main__":
    main()
