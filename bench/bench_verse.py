"""Verse client benchmarks (run: python bench/bench_verse.py [--server HOST:PORT]).

Prints, against the test-side host (tests/verse/host.py, started here in a
process of its own, as a server is: it does not share this interpreter's
lock) or the server named with --server (the reference server built from
ffforks/verse, say; credentials from $MATC_VERSE_USER/$MATC_VERSE_PASSWORD,
default any):

1. connect time (the handshake, a fresh RSA-512 key pair included);
2. push of the whole stdlib after connect (nodes found or created, fragments
   sent until the server's echo agrees, then the read-back by a fresh
   subscription), compile time excluded;
3. pushes of a 10,000- and a 65,000-fragment material to new nodes: seconds
   until the echo agreed, MB/s of command bytes, the CPU seconds of this
   process and of the host's (where /proc tells them), and the read-back;
4. one-constant-edit latency: from the save being seen (recompile included)
   to the server's echo of the one m_fragment_create it takes;
5. (test host only) `matc watch` end to end: a process watching a file, the
   file rewritten with one constant changed, and the time from the write to
   the host holding the new value (change notification, recompile, send,
   all included), median and max of 20 saves.
"""
from __future__ import annotations

import argparse
import os
import re
import signal
import statistics
import subprocess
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


def run(server, host_pid=None) -> None:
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
            host_cpu = cpu_seconds(host_pid) if host_pid else None
            t, cpu = time.monotonic(), time.process_time()
            sync.push(s, node, layout, verify=False, limit=60)
            dt, cpu = time.monotonic() - t, time.process_time() - cpu
            if host_cpu is not None:
                host_cpu = cpu_seconds(host_pid) - host_cpu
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
            hosts = "" if host_cpu is None else f", {host_cpu * 1000:.0f} ms of the host's"
            print(f"{n:,}-fragment push: {dt * 1000:.0f} ms until the echo agreed, {nbytes / 1e6:.2f} MB of "
                  f"commands = {nbytes / dt / 1e6:.1f} MB/s ({cpu * 1000:.0f} ms of this process's CPU: "
                  f"{nbytes / max(cpu, 1e-9) / 1e6:.1f} MB/s{hosts}); read back in {rb * 1000:.0f} ms ({tries} "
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


def host_process():
    """The test host in a process of its own: (Popen, port)."""
    p = subprocess.Popen([sys.executable, "-m", "verse.host", "--port", "0"], cwd=ROOT / "tests",
                         stdout=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True)
    line = p.stdout.readline()
    if not line.startswith("verse test host on "):
        p.kill()
        raise SystemExit(f"the test host did not start: {line!r}")
    return p, int(line.rsplit(":", 1)[1])


def cpu_seconds(pid):
    """User and system CPU seconds of process ``pid``, where /proc has them (else None)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, AttributeError, IndexError):
        return None


def watch_latency(saves: int = 20) -> None:
    """Section 5: a `matc watch` process, a file saved ``saves`` times with one
    constant changed, the time from each write to the host holding it."""
    from verse.host import VerseHost
    env = dict(os.environ, MATC_VERSE_USER="bench", MATC_VERSE_PASSWORD="", PYTHONPATH=str(ROOT))
    with VerseHost() as h, tempfile.TemporaryDirectory() as d:
        f = Path(d) / "edit.mat"
        f.write_text(ONE % 0.1)
        w = subprocess.Popen([sys.executable, "-m", "matc", "watch", "-v", str(f), "--server", h.server], env=env,
                             stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            def red(host):
                frags = host.material_nodes().get("bench_edit", {})
                return next((v[1].get("red") for v in frags.values() if v[0] == 0 and isinstance(v[1], dict)), None)
            if not h.wait_until(lambda host: red(host) == 0.1, 30):
                raise SystemExit("matc watch did not push the material")
            time.sleep(0.2)
            lat = []
            for k in range(saves):
                value = 0.2 + k / 100
                t = time.monotonic()
                f.write_text(ONE % value)
                ok = h.wait_until(lambda host: red(host) == value, 5)
                lat.append(time.monotonic() - t if ok else float("inf"))
                time.sleep(0.05)        # an editor's saves are apart; each is timed alone
        finally:
            w.send_signal(signal.SIGINT)
            try:
                err = w.communicate(timeout=10)[1]
            except subprocess.TimeoutExpired:
                w.kill()
                err = ""
    print(f"matc watch, save -> host holds it: median {statistics.median(lat) * 1000:.1f} ms, "
          f"max {max(lat) * 1000:.1f} ms of {saves} saves (change notification, recompile, send, echo)")
    # watch -v: from the save seen to the echo, and the CPU that took (the rest is waiting for a core)
    seen = [(float(a), float(b)) for a, b in re.findall(r"echo after ([\d.]+) ms \(([\d.]+) ms of CPU\)", err)]
    if seen:
        worst = max(seen)
        print(f"  save seen -> echo (watch -v): median {statistics.median(a for a, _ in seen):.1f} ms, max "
              f"{worst[0]:.1f} ms ({worst[1]:.1f} ms of it CPU); CPU per save max {max(b for _, b in seen):.1f} ms; "
              f"load average {os.getloadavg()[0] if hasattr(os, 'getloadavg') else float('nan'):.1f} on "
              f"{os.cpu_count()} cores")


def main() -> None:
    from matc.system import collector
    collector.tune()        # as `matc push` and `matc watch` run: the collector as matc's own processes set it
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--server", help="HOST:PORT of a running Verse server (default: start the test host)")
    args = ap.parse_args()
    if args.server:
        host, _, port = args.server.rpartition(":")
        print(f"server: {args.server}")
        run((host, int(port)))
        return
    p, port = host_process()
    try:
        print(f"server: the test host (tests/verse/host.py) at 127.0.0.1:{port}, process {p.pid}")
        run(("127.0.0.1", port), p.pid)
    finally:
        p.kill()
        p.wait()
    watch_latency()


if __name__ == "__main__":
    main()
