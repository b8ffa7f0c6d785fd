"""The language server's lints, on processes of matc.lsp.lint_worker.

One process lints one text at a time; a lint whose task is cancelled (a
newer version came, the document closed) kills its process, so stale work
stops at once instead of holding up the next lint.  Idle processes are kept
for the next lint (a start costs an import of the compiler).
"""
from __future__ import annotations

import asyncio
import json
import logging
import os
import sys

from matc.lsp.lint_worker import decode

log = logging.getLogger("matc.lsp")
#: The longest reply line read from a lint process (113,000 findings are ~30 MB).
_REPLY_LIMIT = 1 << 30


class LintFailed(Exception):
    pass


class Linters:
    def __init__(self, size: int = 0):
        self.slots = asyncio.Semaphore(size or max(2, os.cpu_count() or 2))
        self.idle: list = []

    async def _start(self):
        return await asyncio.create_subprocess_exec(
            sys.executable, "-m", "matc.lsp.lint_worker", stdin=asyncio.subprocess.PIPE,
            stdout=asyncio.subprocess.PIPE, limit=_REPLY_LIMIT)

    async def warm(self):
        """Start a process before the first lint needs one."""
        if not self.idle:
            try:
                self.idle.append(await self._start())
            except OSError as e:
                log.warning("no lint process (%s): lints run in the server", e)

    async def lint(self, text: str, path: str, in_server) -> list:
        """matc lint's diagnostics of the text (matc.lsp.lint_worker.lint);
        ``in_server`` (an awaitable function of text and path) lints where no
        process can be started (a frozen interpreter, a sandbox)."""
        async with self.slots:
            try:
                proc = self.idle.pop() if self.idle else await self._start()
            except OSError:
                return await in_server(text, path)
            done = False
            try:
                proc.stdin.write(json.dumps({"text": text, "path": path}).encode() + b"\n")
                await proc.stdin.drain()
                line = await proc.stdout.readline()
                done = bool(line)
            finally:
                if done:
                    self.idle.append(proc)
                else:               # cancelled, or the process died: it is not used again
                    _kill(proc)
        if not line:
            raise LintFailed(f"the lint process ended (exit status {await proc.wait()})")
        reply = json.loads(line)
        if "error" in reply:
            raise LintFailed(reply.get("trace") or reply["error"])
        return [decode(d) for d in reply["diagnostics"]]

    def close(self):
        for proc in self.idle:
            _kill(proc)
        self.idle.clear()


def _kill(proc):
    try:
        proc.kill()
    except ProcessLookupError:
        pass
