"""The language server's lints, on processes of matc.lsp.lint_worker.

One process lints one text at a time and keeps what it analysed of each
document (matc.frontend.incremental), so a document goes back to the process
that linted it last when that one is free.  A lint whose task is cancelled
(a newer version came, the document closed) is told to stop; the process
stops at its next declaration and is used again, or is killed when it does
not stop within STOP_S.  Two documents lint at once on two processes, and
the server answers meanwhile.  A document is formatted by the process that
linted it last too: that one has its parse.
"""
from __future__ import annotations

import asyncio
import itertools
import json
import logging
import os
import sys
from typing import Optional

from matc.lsp.lint_worker import decode
from matc.lsp.publishing import Memo

log = logging.getLogger("matc.lsp")
#: The longest reply line read from a lint process (113,000 findings are ~30 MB).
_REPLY_LIMIT = 1 << 30
#: Seconds a process told to stop may take before it is killed.
STOP_S = 2.0


class LintFailed(Exception):
    pass


class _Worker:
    """One lint process, and the lock held while it lints (or stops)."""

    def __init__(self, proc):
        self.proc, self.lock = proc, asyncio.Lock()
        self.stopping: Optional[str] = None     # the path whose stopped lint it is finishing
        self.working: Optional[str] = None      # the path of the job it is doing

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

    async def _start(self):
        return await asyncio.create_subprocess_exec(
            sys.executable, "-m", "matc.lsp.lint_worker", stdin=asyncio.subprocess.PIPE,
            stdout=asyncio.subprocess.PIPE, limit=_REPLY_LIMIT)

    async def warm(self):
        """Start a process before the first lint needs one."""
        if not self.workers:
            try:
                self.workers.append(_Worker(await self._start()))
            except OSError as e:
                log.warning("no lint process (%s): lints run in the server", e)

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
        if w is None and len(self.workers) < self.size:
            w = _Worker(await self._start())
            self.workers.append(w)
        if w is None:
            w = mine or self.workers[0]
        await w.lock.acquire()
        return w

    async def lint(self, text: str, path: str, in_server) -> list:
        """matc lint's diagnostics of the text (matc.lsp.lint_worker.lint);
        ``in_server`` (an awaitable function of text and path) lints where no
        process can be started (a frozen interpreter, a sandbox)."""
        reply = await self._job({"text": text, "path": path}, path, False)
        if reply is None:
            return await in_server(text, path)
        return self.read.of(path, reply["diagnostics"], lambda t: decode(json.loads(t)))

    async def format(self, text: str, path: str, lines, in_server):
        """matc.lsp.lint_worker.laid_out of the text, in the process that
        linted it last, which has its parse; ``in_server`` (an awaitable
        function of text, path and lines) where no process can be started."""
        reply = await self._job({"text": text, "path": path, "format": lines}, path, True)
        if reply is None:
            return await in_server(text, path, lines)
        return reply["pieces"]

    async def _job(self, message: dict, path: str, wait_for_mine: bool) -> Optional[dict]:
        """The reply of a process to the job; None where none can be started."""
        try:
            w = await self._acquire(path, wait_for_mine)
        except OSError:
            return None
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
        _kill(w.proc)

    def forget(self, path: str):
        """The document closed: its process drops what it kept of it."""
        self.read.forget(path)
        w = self.last.pop(path, None)
        if w is not None:
            try:
                w.send({"forget": path})
            except (OSError, RuntimeError):
                pass

    def close(self):
        for w in self.workers:
            _kill(w.proc)
        self.workers.clear()


def _kill(proc):
    try:
        proc.kill()
    except ProcessLookupError:
        pass
