"""matc lsp over raw bytes: malformed frames never silence the server, and
every request gets a response or an error (issue 25)."""
from __future__ import annotations

import io
import json
import queue
import subprocess
import threading
from pathlib import Path

import pytest

pytest.importorskip("pygls")
import cli_support

from matc.lsp.framing import FrameReader  # noqa: E402

# Every test starts a language server of its own and talks to it through real
# pipes (about a second each on an idle 2-core machine).
pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parent.parent
WAIT_S = 60


def frame(obj, *, header="Content-Length: {n}\r\n\r\n", delta=0) -> bytes:
    body = json.dumps(obj).encode()
    return header.format(n=len(body) + delta).encode() + body


def request(msg_id, method, params=None):
    msg = {"jsonrpc": "2.0", "id": msg_id, "method": method}
    if params is not None:
        msg["params"] = params
    return msg


class Server:
    """`python -m matc lsp` and a thread that reads its messages."""

    def __init__(self, tmp_path):
        self.proc = cli_support.start("lsp", stdin=subprocess.PIPE, stderr=open(tmp_path / "stderr", "wb"),
                                      cwd=tmp_path)
        self.stderr = tmp_path / "stderr"
        self.got: queue.Queue = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        reader = FrameReader(self.proc.stdout)
        while (f := reader.read()) is not None:
            self.got.put(f.value)
        self.got.put(None)

    def send(self, data: bytes):
        self.proc.stdin.write(data)
        self.proc.stdin.flush()

    def response(self, msg_id):
        """The response to msg_id (notifications and other responses skipped)."""
        while True:
            msg = self.got.get(timeout=WAIT_S)
            assert msg is not None, "the server ended"
            if "method" not in msg and msg.get("id") == msg_id:
                return msg

    def start(self):
        self.send(frame(request(1, "initialize", {"capabilities": {}, "processId": None})))
        assert "result" in self.response(1)
        self.send(frame({"jsonrpc": "2.0", "method": "initialized", "params": {}}))

    def finish(self) -> int:
        self.send(frame(request(999, "shutdown")))
        assert self.response(999).get("result", "missing") is None
        self.send(frame({"jsonrpc": "2.0", "method": "exit"}))
        return self.proc.wait(timeout=WAIT_S)


@pytest.fixture
def server(tmp_path):
    s = Server(tmp_path)
    s.start()
    yield s
    if s.proc.poll() is None:
        s.proc.kill()
        s.proc.wait()


HOVER = {"textDocument": {"uri": "untitled:x.mat"}, "position": {"line": 0, "character": 0}}
HOVER7 = request(7, "textDocument/hover", HOVER)


@pytest.mark.parametrize("name, data", [
    ("length not a number", frame(HOVER7, header="Content-Length: abc\r\n\r\n")),
    ("length 20 short", frame(HOVER7, delta=-20)),
    ("length 10 long", frame(HOVER7, delta=10)),
    ("no Content-Length", frame(HOVER7, header="Content-Type: application/json\r\n\r\n")),
    ("lower case", frame(HOVER7, header="content-length: {n}\r\n\r\n")),
    ("no space", frame(HOVER7, header="Content-Length:{n}\r\n\r\n")),
    ("LF only", frame(HOVER7, header="Content-Length: {n}\n\n")),
    ("garbage first", b"\x00\xffgarbage\r\nmore garbage{{{\r\n" + frame(HOVER7)),
])
def test_a_malformed_frame_is_read_or_skipped_and_the_server_goes_on(server, name, data):
    # the message is answered where it can be read (all but garbage), and the next one is
    server.send(data + frame(request(8, "textDocument/hover", HOVER)))
    if name != "garbage first":
        assert server.response(7).get("result", "missing") is None
    assert server.response(8).get("result", "missing") is None
    assert server.finish() == 0
    log = server.stderr.read_text()
    assert log.count("malformed input") == (0 if name in ("lower case", "no space", "LF only") else 1)


def test_invalid_json_gets_a_parse_error_with_its_id(server):
    server.send(b'Content-Length: 30\r\n\r\n{"jsonrpc": "2.0", "id": 5, !}')
    err = server.response(5)["error"]
    assert err["code"] == -32700
    server.send(b"Content-Length: 5\r\n\r\n{]}]}")        # no id to be seen: id null
    assert server.response(None)["error"]["code"] == -32700
    assert server.finish() == 0


def test_params_of_the_wrong_type_get_an_invalid_params_error(server):
    server.send(frame(request(3, "textDocument/hover", "a string")))
    assert server.response(3)["error"]["code"] == -32602
    server.send(frame(request(2, "initialize", "a string")))
    assert server.response(2)["error"]["code"] == -32602
    server.send(frame(request(4, "no/such/method", {})))
    assert server.response(4)["error"]["code"] == -32601
    server.send(frame([1, 2]) + frame({"id": 6, "method": "shutdown"}))   # a batch; no "jsonrpc"
    assert server.response(None)["error"]["code"] == -32600
    assert server.response(6)["error"]["code"] == -32600
    server.send(frame(request(9, "shutdown")))
    assert "result" in server.response(9)
    server.send(frame(request(10, "textDocument/hover", HOVER)))            # after shutdown: an error
    assert server.response(10)["error"]["code"] == -32600
    server.send(frame({"jsonrpc": "2.0", "method": "exit"}))
    assert server.proc.wait(timeout=WAIT_S) == 0


def test_a_stream_that_cannot_be_resynchronised_ends_the_server_with_a_reason(server):
    server.send(b"Content-Length: 50\r\n\r\n" + b"no json here at all " * 4)
    server.proc.stdin.close()
    assert server.proc.wait(timeout=WAIT_S) == 1
    assert "stopping:" in server.stderr.read_text()


def test_the_reader_takes_what_can_be_read():
    msgs = [request(i, "m", {"text": "é😀" * i}) for i in range(3)]
    data = (frame(msgs[0], delta=3) + b"\n\ngarbage\n" + frame(msgs[1], header="CONTENT-LENGTH :{n}\n\n")
            + frame(msgs[2], delta=-7))
    reader = FrameReader(io.BufferedReader(io.BytesIO(data), 7))      # reads of a few bytes at a time
    got = []
    while (f := reader.read()) is not None:
        got.append(f.value)
    assert got == msgs and reader.end_reason is None
    reader = FrameReader(io.BytesIO(b"Content-Length: 99999999999\r\n\r\n{\"id\": 4" + b" " * 100))
    f = reader.read()
    assert f.invalid is not None and f.invalid.id == 4 and "more than" in f.invalid.reason


def opened(uri: str, text: str, version: int = 1) -> bytes:
    return frame({"jsonrpc": "2.0", "method": "textDocument/didOpen", "params": {"textDocument": {
        "uri": uri, "languageId": "matc", "version": version, "text": text}}})


def undefined_names(n: int) -> str:
    return "".join(f"material m{i} {{ output color(front: nope{i}) }}\n" for i in range(n))


def diagnostics_of(server, uri: str, version=None) -> list:
    while True:
        msg = server.got.get(timeout=WAIT_S)
        assert msg is not None, "the server ended"
        p = msg.get("params") or {}
        if msg.get("method") == "textDocument/publishDiagnostics" and p["uri"] == uri and \
                (version is None or p.get("version") == version):
            return p["diagnostics"]


def _lint_processes(pid: int) -> set:
    """The process ids of the server's lint processes."""
    out = set()
    for proc in Path("/proc").glob("[0-9]*"):
        try:
            ppid = int((proc / "stat").read_text().rsplit(")", 1)[1].split()[1])
            if ppid == pid and b"lint_worker" in (proc / "cmdline").read_bytes():
                out.add(int(proc.name))
        except (OSError, ValueError, IndexError):
            continue
    return out


def _busy_lint_processes(pid: int) -> int:
    """The server's lint processes with a thread running (not all waiting for work)."""
    count = 0
    for proc in Path("/proc").glob("[0-9]*"):
        try:
            ppid = int((proc / "stat").read_text().rsplit(")", 1)[1].split()[1])
            if ppid != pid or b"lint_worker" not in (proc / "cmdline").read_bytes():
                continue
            states = [t.read_text().rsplit(")", 1)[1].split()[0] for t in proc.glob("task/*/stat")]
        except (OSError, ValueError, IndexError):
            continue
        count += any(s in "RD" for s in states)
    return count


def _wait_until_idle(pid: int, quiet_s: float = 1.0):
    """Until no lint process has run for ``quiet_s``: a snapshot of idle is not
    enough, as a job sent just before a close is read (and then stopped) after it."""
    import time
    deadline = time.monotonic() + 30     # a stop takes a declaration; the lint it stops, minutes
    quiet_since = None
    while time.monotonic() < deadline:
        now = time.monotonic()
        if _busy_lint_processes(pid):
            quiet_since = None
        elif quiet_since is None:
            quiet_since = now
        elif now - quiet_since >= quiet_s:
            return
        time.sleep(0.05)
    raise AssertionError("a lint process was still running 30 s later: the stale lint was not stopped")


def test_published_diagnostics_are_bounded_with_a_count_of_the_rest(server, tmp_path):
    from matc.lsp.server import MAX_PUBLISHED
    doc = (tmp_path / "many.mat").as_uri()
    server.send(opened(doc, undefined_names(MAX_PUBLISHED + 25)))
    got = diagnostics_of(server, doc, 1)
    assert len(got) == MAX_PUBLISHED + 1 and all(d["code"] == "E104" for d in got[:-1])
    assert got[-1]["message"].startswith("and 25 more findings") and got[-1]["range"]["start"]["line"] == MAX_PUBLISHED
    assert server.finish() == 0


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="counts processes in /proc")
def test_a_long_lint_holds_up_no_other_document_and_closing_cancels_it(server, tmp_path):
    import time
    big, small = (tmp_path / "big.mat").as_uri(), (tmp_path / "small.mat").as_uri()
    server.send(opened(big, undefined_names(100_000)))        # 20 s of lint on a quiet machine, minutes on a loaded one
    start = time.monotonic()
    server.send(opened(small, "material s { output color(front: nowhere) }\n"))
    assert [d["code"] for d in diagnostics_of(server, small, 1)] == ["E104"]
    server.send(frame(request(20, "textDocument/hover", {"textDocument": {"uri": small},
                                                         "position": {"line": 0, "character": 35}})))
    assert "result" in server.response(20)
    assert time.monotonic() - start < 20          # neither waited for the big document's lint
    # the big document's lint runs on, in a share each of two processes (matc.lsp.linting._sharers; seen within
    # 10 s: one look may fall between its job's text arriving and its parse, or on a moment its threads all wait)
    deadline = time.monotonic() + 10
    while _busy_lint_processes(server.proc.pid) < 1:
        assert time.monotonic() < deadline, "no lint process busy with the big document"
        time.sleep(0.05)
    processes = _lint_processes(server.proc.pid)
    # a newer version of the big document: its stale lint stops at once, the new text is linted
    server.send(frame({"jsonrpc": "2.0", "method": "textDocument/didChange", "params": {
        "textDocument": {"uri": big, "version": 2},
        "contentChanges": [{"text": "material b { output color(front: rgb(1, 0, 0)) }\n"}]}}))
    assert diagnostics_of(server, big, 2) == []
    _wait_until_idle(server.proc.pid)
    assert _lint_processes(server.proc.pid) == processes    # told to stop, not killed: what it kept survives
    server.send(opened((tmp_path / "big2.mat").as_uri(), undefined_names(100_000)))
    server.send(frame({"jsonrpc": "2.0", "method": "textDocument/didClose", "params": {
        "textDocument": {"uri": (tmp_path / "big2.mat").as_uri()}}}))
    assert diagnostics_of(server, (tmp_path / "big2.mat").as_uri()) == []
    _wait_until_idle(server.proc.pid)
    server.send(opened((tmp_path / "big3.mat").as_uri(), undefined_names(100_000)))
    assert server.finish() == 0 and time.monotonic() - start < 50     # shutdown answered mid-lint


def test_a_document_over_the_size_limit_gets_e112_and_no_edits(server, tmp_path):
    from matc.limits import MAX_TEXT_BYTES
    doc = (tmp_path / "huge.mat").as_uri()
    line = "# " + "x" * 1000 + "\n"
    server.send(opened(doc, "material h { output color(front: view()) }\n" + line * (MAX_TEXT_BYTES // len(line) + 1)))
    assert [d["code"] for d in diagnostics_of(server, doc, 1)] == ["E112"]
    for n, method in enumerate(("textDocument/formatting", "textDocument/foldingRange", "textDocument/hover")):
        params = {"textDocument": {"uri": doc}, "options": {"tabSize": 4, "insertSpaces": True},
                  "position": {"line": 0, "character": 0}}
        server.send(frame(request(30 + n, method, params)))
        assert server.response(30 + n).get("result", "missing") is None
    assert server.finish() == 0


def test_where_no_lint_process_starts_the_server_lints_itself():
    import asyncio
    from matc.lsp.lint_worker import lint
    from matc.lsp.linting import Linters

    class NoProcesses(Linters):
        async def _start(self):
            raise OSError("no processes here")

    async def run():
        linters = NoProcesses()
        await linters.warm()
        text = "material s { output color(front: nowhere) }\n"
        return await linters.lint(text, "s.mat", lambda t, p: asyncio.to_thread(lint, t, p))
    assert [d.code for d in asyncio.run(run())] == ["E104"]

    async def formatted():      # and formats itself
        return await NoProcesses().format("material s {}\n", "s.mat", None, lambda t, p, lines: asyncio.sleep(0, [t]))
    assert asyncio.run(formatted()) == ["material s {}\n"]


def test_a_format_waits_for_the_process_busy_with_its_document_not_for_one_busy_with_another():
    import asyncio
    from matc.lsp.linting import Linters, _Worker

    async def run():
        linters = Linters(size=2)
        mine, other = _Worker(None), _Worker(None)     # no process needed: none is started or sent to
        linters.workers, linters.last["a.mat"] = [mine, other], mine
        await mine.lock.acquire()
        mine.working = "a.mat"          # linting a.mat: a format of a.mat waits for it, a lint does not
        waiting = asyncio.ensure_future(linters._acquire("a.mat", wait_for_mine=True))
        assert await linters._acquire("a.mat") is other
        other.lock.release()
        await asyncio.sleep(0)
        assert not waiting.done()
        mine.working = None
        mine.lock.release()
        assert await asyncio.wait_for(waiting, 60) is mine
        mine.working = "b.mat"          # busy with another document: a free process formats a.mat
        assert await asyncio.wait_for(linters._acquire("a.mat", wait_for_mine=True), 60) is other
    asyncio.run(run())


def test_a_lint_process_formats_what_it_linted_from_that_lints_parse():
    """A format job after a lint job of the same text is answered with matc
    fmt's layout of each declaration, or of those a range touches, and a
    text that does not parse with null (that the format parses nothing the
    lint parsed: tests/test_incremental)."""
    import sys
    from matc.frontend.format import format_source
    text = "".join(f"material m{i} {{a=rgb({i},0,0)\noutput color(front:a)}}\n" for i in range(20))
    proc = cli_support.start(program=(sys.executable, "-m", "matc.lsp.lint_worker"), stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE)
    try:
        for job in ({"id": 1, "text": text, "path": "/nowhere/f.mat"},
                    {"id": 2, "text": text, "path": "/nowhere/f.mat", "format": None},
                    {"id": 3, "text": text, "path": "/nowhere/f.mat", "format": [4, 4]},
                    {"id": 4, "text": "material m {", "path": "/nowhere/f.mat", "format": None}):
            proc.stdin.write(json.dumps(job).encode() + b"\n")
        proc.stdin.flush()
        replies = [json.loads(proc.stdout.readline()) for _ in range(4)]
    finally:
        proc.kill()
    assert [r["id"] for r in replies] == [1, 2, 3, 4] and "diagnostics" in replies[0]
    whole = format_source(text, "/nowhere/f.mat")
    assert "".join(new for _, _, new in replies[1]["pieces"]) == whole
    # line 4 is m1's second line: m1's piece, with the blank line the whole layout puts before it
    assert replies[2]["pieces"] == [[3, 4, "\n" + whole.split("\n\n")[1] + "\n"]]
    assert replies[3]["pieces"] is None


@pytest.mark.parametrize("last", [b'{"id": 1, "text": "material', b""])
def test_a_lint_process_ends_when_the_server_does(last):
    """Its input closed, even in the middle of a job's line or of a long lint,
    the process ends at once (it used to wait for ever on a line cut short)."""
    import sys
    import time
    psutil = pytest.importorskip("psutil")      # installed with the dask extra
    proc = cli_support.start(program=(sys.executable, "-m", "matc.lsp.lint_worker"), stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE)
    try:
        # a first job's reply: the process is up and waits for the next job
        proc.stdin.write(json.dumps({"id": 1, "text": "material m { output color(front: 1) }\n",
                                     "path": "/nowhere/small.mat"}).encode() + b"\n")
        proc.stdin.flush()
        assert json.loads(proc.stdout.readline())["id"] == 1
        threading.Thread(target=proc.stdout.read, daemon=True).start()     # whatever it writes next is read
        cpu = psutil.Process(proc.pid).cpu_times
        before = cpu().user + cpu().system
        job = {"id": 0, "text": undefined_names(100_000), "path": "/nowhere/big.mat"}
        proc.stdin.write(json.dumps(job).encode() + b"\n" + last)
        proc.stdin.flush()
        # the long lint has begun: its process has spent 0.2 CPU s on it (reading the job is ~10 ms; the whole lint
        # takes seconds)
        deadline = time.monotonic() + WAIT_S
        while cpu().user + cpu().system - before < 0.2:
            assert time.monotonic() < deadline, "the long lint did not start"
            time.sleep(0.01)
        proc.stdin.close()
        assert proc.wait(timeout=30) == 0
    finally:
        proc.kill()
