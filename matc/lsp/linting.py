"""The language server's lints, on processes of matc.lsp.lint_worker.

One process lints one text at a time and keeps what it analysed of each
document (matc.frontend.incremental), so a document goes back to the process
that linted it last when that one is free.  A lint whose task is cancelled
(a newer version came, the document closed) is told to stop; the process
stops at its next declaration and is used again, or is killed when it does
not stop within STOP_S.  Two documents lint at once on two processes, and
the server answers meanwhile.  A document is formatted by the process that
linted it last too: that one has its parse.

A big document (SPLIT_MIN_CHARS) is opened in shares: each free process
lints the file's functions and imports and a share of its materials (a part
of the text, matc.frontend.chunks.share_of), and the findings are merged as
one lint of the whole gives them (merged).  Its edits and formatting go on
in shares, each process from what it kept of its own, until a syntax error
(whose recovery may read on into the next share) or a material name defined
twice: from then on one process does it whole.  While processes lint shares
one more may be started, so that no other document waits for them.
"""
from __future__ import annotations

import asyncio
import collections
import itertools
import json
import logging
import os
import re
import sys
from typing import Optional

from matc.lsp.lint_worker import MAX_SHARES, decode
from matc.lsp.publishing import Memo

log = logging.getLogger("matc.lsp")
#: The longest reply line read from a lint process (113,000 findings are ~30 MB).
_REPLY_LIMIT = 1 << 30
#: Seconds a process told to stop may take before it is killed.
STOP_S = 2.0


#: The processes started before the first lint (each one's memory is a
#: parser, the passes and what it keeps of the documents it linted).
WARM = 2
#: A document of this many characters or more is linted in shares at its open (Linters._sharers).
SPLIT_MIN_CHARS = 40_000
# at a line's start, found by the newline before it (the text's first line
# given one too): a literal first character the scan looks for at C speed,
# where ``^`` in MULTILINE mode is tried at every character (0.7 -> 0.15 ms of 5,000 lines)
_MATERIAL_NAME = re.compile(r"\nmaterial\b[ \t]*([A-Za-z_][A-Za-z0-9_]*)?")


def shareable(text: str, path: str) -> bool:
    """Whether the text may be linted in shares: matc source whose
    materials' names, as found at the start of a line, are there and each
    once (a material defined twice is told in one process)."""
    from matc.system.inputs import kind_by_extension
    if kind_by_extension(path) not in (None, "mat"):
        return False
    names = _MATERIAL_NAME.findall("\n" + text)
    return "" not in names and len(set(names)) == len(names)


#: What the whole file's lint reports only where each share's does: an
#: import that no material uses (W408); a suppression that hides nothing,
#: which is not told in a file with errors (W990, matc.project.suppress).
_EVERY_SHARES = frozenset({"W408", "W990"})


def merged(parts: list) -> list:
    """One lint's diagnostics from those of its shares ((in the file, on its
    imports) each, as matc.lsp.lint_worker.lint_parts gives them): what
    every share reports once (its functions', its imports'), an unused
    import or suppression only where every share reports it (_EVERY_SHARES),
    in matc lint's order."""
    from matc.diagnostics import Diagnostic
    n = len(parts)
    unused = collections.Counter((d.code, d.message, d.span) for here, _ in parts for d in here
                                 if d.code in _EVERY_SHARES)
    here, seen = [], set()
    for got, _ in parts:
        for d in got:
            k = (d.code, d.message, d.span)
            if k not in seen and (d.code not in _EVERY_SHARES or unused[k] == n):
                seen.add(k)
                here.append(d)
    elsewhere, seen = [], set()
    for _, got in parts:
        for d in got:
            k = (d.code, d.message, d.span, d.notes)
            if k not in seen:
                seen.add(k)
                elsewhere.append(d)
    here.sort(key=Diagnostic.sort_key)
    # shown on an import: in the order of where they are (the note "here")
    elsewhere.sort(key=lambda d: (d.notes[0].span.file, d.notes[0].span.line, d.notes[0].span.col, d.code,
                                  d.message))
    return here + elsewhere


class LintFailed(Exception):
    pass


class _Worker:
    """One lint process, and the lock held while it lints (or stops)."""

    def __init__(self, proc):
        self.proc, self.lock = proc, asyncio.Lock()
        self.stopping: Optional[str] = None     # the path whose stopped lint it is finishing
        self.working: Optional[str] = None      # the path of the job it is doing
        self.sharing = False                    # the job is a share of a document (Linters._lint_shares)

    def send(self, message: dict):
        self.proc.stdin.write(json.dumps(message).encode() + b"\n")

    async def reply(self, job_id) -> Optional[dict]:
        """The reply to ``job_id`` (older ones, of stopped jobs, are passed over); None if the process ended."""
        while True:
            line = await self.proc.stdout.readline()
            if not line:
                return None
            got = json.loads(line)
            if got.get("id") == job_id:
                return got


class Linters:
    def __init__(self, size: int = 0):
        self.size = size or max(2, os.cpu_count() or 2)
        self.workers: list[_Worker] = []
        self.last: dict[str, _Worker] = {}          # path -> the process that linted it last
        self.ids = itertools.count(1)
        self._stopping: set = set()                 # tasks that wait for a stopped job's end
        self.read = Memo()                          # each document's findings, by their JSON text as last read
        self.split: dict[str, list] = {}            # path -> the processes that lint a share of it each

    async def _start(self):
        return await asyncio.create_subprocess_exec(
            sys.executable, "-m", "matc.lsp.lint_worker", stdin=asyncio.subprocess.PIPE,
            stdout=asyncio.subprocess.PIPE, limit=_REPLY_LIMIT)

    async def warm(self):
        """Start WARM processes before the first lint needs them (a big
        document's open is linted in shares on those free: see _sharers);
        more are started as lints need them."""
        while len(self.workers) < min(self.size, WARM):
            try:
                self.workers.append(_Worker(await self._start()))
            except OSError as e:
                log.warning("no lint process (%s): lints run in the server", e)
                return

    async def _acquire(self, path: str, wait_for_mine: bool = False) -> _Worker:
        """A free process, the one that linted ``path`` last if it is free (or
        only stopping a lint of it); a new one while there are fewer than size.
        ``wait_for_mine``: the one that linted it last also where it is busy with
        this path (its parse is worth the wait), not with another one."""
        mine = self.last.get(path)
        free = [w for w in self.workers if not w.lock.locked()]
        ours = mine is not None and (mine in free or mine.stopping == path or (wait_for_mine and mine.working == path))
        w = mine if ours else None
        if w is None and free:
            w = free[0]
        # one more while processes lint shares of a document: no other document waits for those
        if w is None and len(self.workers) < self.size + any(x.sharing for x in self.workers):
            w = _Worker(await self._start())
            self.workers.append(w)
        if w is None:
            w = mine or self.workers[0]
        await w.lock.acquire()
        return w

    async def lint(self, text: str, path: str, in_server, ahead=None) -> list:
        """matc lint's diagnostics of the text (matc.lsp.lint_worker.lint);
        ``in_server`` (an awaitable function of text and path) lints where no
        process can be started (a frozen interpreter, a sandbox); ``ahead``
        (where given) is handed each share's findings as they come, the
        others still linting (the server converts them meanwhile)."""
        sharers = self._sharers(text, path)
        if sharers:
            got = await self._lint_shares(text, path, sharers, ahead)
            if got is not None:
                return got
        reply = await self._job({"text": text, "path": path}, path, False)
        if reply is None:
            return await in_server(text, path)
        return self.read.of(path, reply["diagnostics"], lambda t: decode(json.loads(t)))

    def _sharers(self, text: str, path: str) -> Optional[list]:
        """The processes that lint a share each of the text, or None where one
        lints it whole: a big document no process has linted yet (its open),
        when two are free, and then at each edit while it parses cleanly (each
        process keeps its share's analysis: matc.frontend.incremental)."""
        ws = self.split.get(path)
        if ws is not None:
            if all(w in self.workers for w in ws) and shareable(text, path):
                return ws
            del self.split[path]
            return None
        if path in self.last or len(text) < SPLIT_MIN_CHARS or not shareable(text, path):
            return None
        free = [w for w in self.workers if not w.lock.locked()]
        return free[:MAX_SHARES] if len(free) >= 2 else None

    async def _lint_shares(self, text: str, path: str, ws: list, ahead=None) -> Optional[list]:
        """The text's diagnostics, a share linted by each process and merged
        (merged); None where a share cannot be parsed apart (a syntax error):
        then the document is linted whole, by the first of them, from now on."""
        self.split[path] = ws
        parts: list = [None] * len(ws)

        def read(k: int, r: dict):      # as it comes: the slower shares are still linting
            got = self.read.of(f"{path}\0{k}", r["diagnostics"], lambda t: decode(json.loads(t)))
            parts[k] = (got[:r["here"]], got[r["here"]:])
            if ahead is not None and not all(parts):
                ahead(got)
        if await self._on_shares(ws, {"text": text, "path": path}, path, read) is None:
            return None
        return merged(parts)

    async def format(self, text: str, path: str, lines, in_server):
        """matc.lsp.lint_worker.laid_out of the text, in the process that
        linted it last, which has its parse; ``in_server`` (an awaitable
        function of text, path and lines) where no process can be started."""
        ws = self.split.get(path)
        if ws is not None and all(w in self.workers for w in ws):
            got = await self._on_shares(ws, {"text": text, "path": path, "format": lines}, path)
            if got is not None and all(r["pieces"] is not None for r in got):
                return sorted((p for r in got for p in r["pieces"]), key=lambda p: p[0])
        reply = await self._job({"text": text, "path": path, "format": lines}, path, True)
        if reply is None:
            return await in_server(text, path, lines)
        return reply["pieces"]

    async def _on_shares(self, ws: list, message: dict, path: str, each=None) -> Optional[list]:
        """Each process's reply to the job for its share (k of len(ws)), each
        one handed to ``each(k, reply)`` as it comes (not one that is unshared);
        None where one cannot do its share apart (a syntax error, a declaration
        starting on the line one ends), and the document is done whole from then on."""
        async def share(k: int, w: _Worker):
            await w.lock.acquire()
            w.sharing = True
            try:
                reply = await self._run_on(w, {**message, "share": [k, len(ws)]}, path)
            finally:
                w.sharing = False
            if each is not None and not reply.get("unshared"):
                each(k, reply)
            return reply
        replies = await asyncio.gather(*(share(k, w) for k, w in enumerate(ws)))
        self.last[path] = ws[0]
        if any(r.get("unshared") for r in replies):
            self.split.pop(path, None)
            for k, w in enumerate(ws):
                self.read.forget(f"{path}\0{k}")
                if k:           # the first does it whole from now on; the others drop what they kept
                    _send(w, {"forget": path})
            return None
        return replies

    async def _job(self, message: dict, path: str, wait_for_mine: bool) -> Optional[dict]:
        """The reply of a process to the job; None where none can be started."""
        try:
            w = await self._acquire(path, wait_for_mine)
        except OSError:
            return None
        return await self._run_on(w, message, path)

    async def _run_on(self, w: _Worker, message: dict, path: str) -> dict:
        """The reply of ``w`` (its lock held, released here) to the job."""
        job_id = next(self.ids)
        handed_on = False
        w.working = path
        try:
            self.last[path] = w
            w.send({"id": job_id, **message})
            await w.proc.stdin.drain()
            reply = await w.reply(job_id)
        except asyncio.CancelledError:
            handed_on = self._stop(w, job_id, path)
            raise
        except OSError:
            reply = None
        finally:
            w.working = None
            if not handed_on:
                w.lock.release()
        if reply is None:
            self._drop(w)
            raise LintFailed(f"the lint process ended (exit status {await w.proc.wait()})")
        if "error" in reply:
            raise LintFailed(reply.get("trace") or reply["error"])
        return reply

    def _stop(self, w: _Worker, job_id, path: str) -> bool:
        """Tell the process to stop the job; a task waits for it to (and
        keeps the lock meanwhile).  False where the process is gone."""
        try:
            w.send({"cancel": job_id})
        except (OSError, RuntimeError):
            self._drop(w)
            return False
        w.stopping = path

        async def wait():
            try:
                if await asyncio.wait_for(w.reply(job_id), STOP_S) is None:
                    self._drop(w)
            except (asyncio.TimeoutError, OSError, ValueError):
                self._drop(w)
            finally:
                w.stopping = None
                w.lock.release()
        task = asyncio.get_running_loop().create_task(wait())
        self._stopping.add(task)
        task.add_done_callback(self._stopping.discard)
        return True

    def _drop(self, w: _Worker):
        if w in self.workers:
            self.workers.remove(w)
        for path in [p for p, x in self.last.items() if x is w]:
            del self.last[path]
        for path in [p for p, ws in self.split.items() if w in ws]:
            del self.split[path]
        _kill(w.proc)

    def forget(self, path: str):
        """The document closed: its processes drop what they kept of it."""
        self.read.forget(path)
        ws = self.split.pop(path, [])
        for k in range(len(ws)):
            self.read.forget(f"{path}\0{k}")
        w = self.last.pop(path, None)
        for w in {*ws, *([w] if w is not None else [])}:
            _send(w, {"forget": path})

    def close(self):
        for w in self.workers:
            _kill(w.proc)
        self.workers.clear()


def _send(w: _Worker, message: dict):
    """Send what needs no reply (a process that is gone needs it no more)."""
    try:
        w.send(message)
    except (OSError, RuntimeError):
        pass


def _kill(proc):
    try:
        proc.kill()
    except ProcessLookupError:
        pass
