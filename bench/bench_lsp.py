"""matc lsp: how long after an edit the diagnostics arrive, on a 5,000-line
.mat file and a 3 MB VML file (a real server over stdio; the time includes
the server's debounce, matc.lsp.server.DEBOUNCE_S); and, on the .mat file,
medians of ROUNDS rounds of: diagnostics after didOpen, after a one-character
edit in the last material, a hover right after that edit, formatting,
diagnostics after a new line near the top (every material below moves) and
then a range format of one line of the last material; and
a 1 MB file with 10,000 findings: its diagnostics after didOpen, and how long
hovers in another document take meanwhile.

    python bench/bench_lsp.py [--mat-only] [ROOT ...]

Each ROOT is a matc source tree the server is run from (default: this one);
with several, the .mat figures of each are printed with their ratio to the
first's, measured in the same run.  Prints numbers, asserts nothing."""
from __future__ import annotations

import argparse
import asyncio
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from lsprotocol import types as T
from pygls.uris import from_fs_path
from pytest_lsp import make_test_lsp_client

import matc

ROOT = Path(__file__).resolve().parent.parent
EDITS = 5
ROUNDS = 3


def big_mat(lines: int) -> str:
    out, n = ["fn tint(x, c) = x * c", ""], 0
    while len(out) < lines:
        out += [f"material m{n} {{", '    uv = geometry("map_u", "map_v", "")',
                "    n = noise(perlin, uv * 8)"]
        out += [f"    b{i} = tint(n, rgb({i % 10} / 10, 0.5, 0.25)) + b{i - 1}" if i else "    b0 = n * 2"
                for i in range(12)]
        out += ["    output color(front: b11 * light(direct_and_ambient, falloff: 0.1))", "}", ""]
        n += 1
    return "\n".join(out) + "\n"


def big_vml(size: int) -> str:
    parts, n = ['<?xml version="1.0"?>\n<vml version="1.0">\n'], 0
    while sum(map(len, parts)) < size:
        frags = ['    <fragment-output id="f0"><label>color</label><front>f1</front></fragment-output>']
        frags += [f'    <fragment-blender id="f{i}"><type>add</type><data_a>f{i + 1}</data_a>'
                  f'<data_b>f{i + 1}</data_b></fragment-blender>' for i in range(1, 40)]
        frags += ['    <fragment-color id="f40"><color>0.5 0.5 0.5</color></fragment-color>']
        parts.append(f'<node-material id="n{n + 1}" name="m{n}">\n  <fragments>\n' + "\n".join(frags)
                     + "\n  </fragments>\n</node-material>\n")
        n += 1
    return "".join(parts) + "</vml>\n"


async def round_trips(client, path: Path, text: str, edit_line: int, edit: str) -> list[float]:
    uri = from_fs_path(str(path))
    got: dict[int, float] = {}
    done = asyncio.Event()
    want = {"v": 1}

    def on_diags(params):
        if params.uri == uri and params.version == want["v"]:
            got[params.version] = time.perf_counter()
            done.set()

    client.protocol.fm.features[T.TEXT_DOCUMENT_PUBLISH_DIAGNOSTICS] = lambda params: on_diags(params)
    client.text_document_did_open(T.DidOpenTextDocumentParams(T.TextDocumentItem(uri, "matc", 1, text)))
    await asyncio.wait_for(done.wait(), 600)
    times = []
    for v in range(2, EDITS + 2):
        done.clear()
        want["v"] = v
        start = time.perf_counter()
        client.text_document_did_change(T.DidChangeTextDocumentParams(
            T.VersionedTextDocumentIdentifier(version=v, uri=uri),
            [T.TextDocumentContentChangePartial(range=T.Range(T.Position(edit_line, 0), T.Position(edit_line, 0)),
                                                text=edit)]))
        await asyncio.wait_for(done.wait(), 600)
        times.append(got[v] - start)
    return times


async def request_time(make) -> float:
    start = time.perf_counter()
    await make()
    return time.perf_counter() - start


async def mat_round(client, directory: Path, text: str, r: int, times: dict[str, list[float]]):
    """Open, one-character edit, hover, formatting, new line, range format, on a fresh document."""
    lines = text.split("\n")
    last = max(i for i, s in enumerate(lines) if s.startswith("    b0 = "))
    path = directory / f"round{r}.mat"
    uri = from_fs_path(str(path))
    arrived: dict[int, asyncio.Event] = {1: asyncio.Event(), 2: asyncio.Event()}
    stamps: dict[int, float] = {}

    def on_diags(params, uri=uri, arrived=arrived, stamps=stamps):
        if params.uri == uri and params.version in arrived:
            stamps[params.version] = time.perf_counter()
            arrived[params.version].set()

    client.protocol.fm.features[T.TEXT_DOCUMENT_PUBLISH_DIAGNOSTICS] = on_diags
    start = time.perf_counter()
    client.text_document_did_open(T.DidOpenTextDocumentParams(T.TextDocumentItem(uri, "matc", 1, text)))
    await asyncio.wait_for(arrived[1].wait(), 600)
    times["didOpen"].append(stamps[1] - start)
    start = time.perf_counter()
    client.text_document_did_change(T.DidChangeTextDocumentParams(
        T.VersionedTextDocumentIdentifier(version=2, uri=uri),
        [T.TextDocumentContentChangePartial(range=T.Range(T.Position(last, 9), T.Position(last, 9)),
                                            text=" ")]))
    times["hover"].append(await request_time(lambda: client.text_document_hover_async(T.HoverParams(
        T.TextDocumentIdentifier(uri), T.Position(last, 4)))))
    await asyncio.wait_for(arrived[2].wait(), 600)
    times["edit"].append(stamps[2] - start)
    times["formatting"].append(await request_time(lambda: client.text_document_formatting_async(
        T.DocumentFormattingParams(T.TextDocumentIdentifier(uri), T.FormattingOptions(4, True)))))
    arrived[3] = asyncio.Event()
    start = time.perf_counter()
    client.text_document_did_change(T.DidChangeTextDocumentParams(
        T.VersionedTextDocumentIdentifier(version=3, uri=uri),
        [T.TextDocumentContentChangePartial(range=T.Range(T.Position(3, 0), T.Position(3, 0)), text="\n")]))
    await asyncio.wait_for(arrived[3].wait(), 600)
    times["newline"].append(stamps[3] - start)
    times["range"].append(await request_time(lambda: client.text_document_range_formatting_async(
        T.DocumentRangeFormattingParams(T.TextDocumentIdentifier(uri), T.Range(T.Position(last + 1, 0),
                                        T.Position(last + 1, 1)), T.FormattingOptions(4, True)))))
    client.text_document_did_close(T.DidCloseTextDocumentParams(T.TextDocumentIdentifier(uri)))


def many_findings(size: int) -> str:
    """About ``size`` bytes of materials with one finding each (an undefined name), ~100 bytes apiece."""
    out, n = [], 0
    while sum(map(len, out)) < size:
        out.append(f"material m{n} {{\n    base = rgb(0.5, 0.25, 0.125)\n    output color(front: base * nope{n})\n}}\n")
        n += 1
    return "".join(out)


async def findings_round(client, directory: Path):
    """didOpen of a 1 MB file with 10,000 findings: when its diagnostics
    come, and the hovers of another document answered meanwhile."""
    text = many_findings(1 << 20)
    big, small = directory / "findings.mat", directory / "small.mat"
    big_uri, small_uri = from_fs_path(str(big)), from_fs_path(str(small))
    arrived = asyncio.Event()

    def on_diags(params):
        if params.uri == big_uri:
            arrived.set()
    client.protocol.fm.features[T.TEXT_DOCUMENT_PUBLISH_DIAGNOSTICS] = on_diags
    client.text_document_did_open(T.DidOpenTextDocumentParams(T.TextDocumentItem(
        small_uri, "matc", 1, "material s {\n    a = rgb(1, 0, 0)\n    output color(front: a)\n}\n")))
    start = time.perf_counter()
    client.text_document_did_open(T.DidOpenTextDocumentParams(T.TextDocumentItem(big_uri, "matc", 1, text)))
    hovers = []
    while not arrived.is_set():
        hovers.append(await request_time(lambda: client.text_document_hover_async(T.HoverParams(
            T.TextDocumentIdentifier(small_uri), T.Position(1, 4)))))
        await asyncio.sleep(0.2)
    took = time.perf_counter() - start
    print(f"{big.name}: {len(text) / 2**20:.1f} MiB, {text.count('material')} findings: diagnostics {took * 1000:.0f} ms "
          f"after didOpen; {len(hovers)} hovers of another document meanwhile, median "
          f"{statistics.median(hovers) * 1000:.0f} ms, max {max(hovers) * 1000:.0f} ms")
    for uri in (big_uri, small_uri):
        client.text_document_did_close(T.DidCloseTextDocumentParams(T.TextDocumentIdentifier(uri)))


async def server_for(root: Path):
    client = make_test_lsp_client()
    # run from the tree itself: `python -m` puts the working directory before
    # PYTHONPATH, so a server started from another checkout would run that one's code
    await client.start_io(sys.executable, "-m", "matc", "lsp", env={**os.environ, "PYTHONPATH": str(root)}, cwd=str(root))
    await client.initialize_session(T.InitializeParams(capabilities=T.ClientCapabilities()))
    await asyncio.sleep(2)          # the server started (and its lint process, where it has one)
    return client


async def main(roots: list[Path], mat_only: bool):
    text = big_mat(5000)
    with tempfile.TemporaryDirectory() as d:
        clients = [await server_for(root) for root in roots]
        times = [{"didOpen": [], "edit": [], "hover": [], "formatting": [], "newline": [], "range": []} for _ in roots]
        for r in range(ROUNDS):         # the trees' rounds interleaved: a change of load falls on all
            for k, client in enumerate(clients):
                await mat_round(client, Path(d), text, r * len(roots) + k, times[k])
        medians = [{k: statistics.median(v) for k, v in t.items()} for t in times]
        for root, client, m in zip(roots, clients, medians):
            print(f"{root}: {text.count(chr(10))} lines, medians of {ROUNDS}: " + ", ".join(
                f"{k} {v * 1000:.0f} ms" for k, v in m.items()))
            await client.shutdown_session()
            await client.stop()
        for root, m in zip(roots[1:], medians[1:]):
            print(f"{root} / {roots[0]}: " + ", ".join(f"{k} {m[k] / medians[0][k]:.2f}" for k in m))
        if mat_only:
            return
        client = await server_for(roots[-1])
        await findings_round(client, Path(d))
        mat, vml = Path(d) / "big.mat", Path(d) / "big.vml"
        for path, text, line, edit in ((mat, text, 2, "# an edit\n"),
                                       (vml, big_vml(3 << 20), 1, "<!-- an edit -->\n")):
            path.write_text(text)
            t = await round_trips(client, path, text, line, edit)
            start = time.perf_counter()
            matc.lint(matc.Source(text, str(path)))
            alone = time.perf_counter() - start
            print(f"{path.name}: {text.count(chr(10))} lines, {len(text) / 2**20:.1f} MiB: diagnostics "
                  f"{statistics.median(t) * 1000:.0f} ms after an edit (median of {len(t)}; "
                  f"min {min(t) * 1000:.0f}, max {max(t) * 1000:.0f}); matc.lint of the same text in this "
                  f"process {alone * 1000:.0f} ms (ratio {statistics.median(t) / alone:.2f})")
        await client.shutdown_session()
        await client.stop()


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mat-only", action="store_true", help="only the .mat rounds (not the 1 MB, .mat and VML edits)")
    ap.add_argument("roots", nargs="*", type=Path, metavar="ROOT",
                    help="matc source trees to run the server from (default: this one)")
    args = ap.parse_args()
    asyncio.run(main([r.resolve() for r in args.roots] or [ROOT], args.mat_only))
