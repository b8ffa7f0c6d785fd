"""Material previews in the editor: a code lens on each material runs the
command COMMAND, which bakes a small preview (matc preview's lit sphere, by
the run layer's render_preview), and the material's hover shows it once it
exists (a ``file:`` image link in the hover's markdown).

What is baked is the material's text alone (matc.lsp.features.focus: the
file with its other materials left out, so that their errors stop nothing),
as a PREVIEW_SIZE-pixel PNG in "previews" under matc's cache directory
(matc.project.cache.cache_dir: $MATC_CACHE_DIR, else the user's cache
directory), never beside the document.  A preview's name is a hash of the
document's path and the material's name, then one of the text baked: a
hover shows the preview of exactly the text it is on, and a bake removes
that material's older previews, so the folder holds one per material.

Each bake runs in a process of its own (matc.lsp.preview_worker): it loads
numpy and OpenImageIO and takes seconds, and the server answers meanwhile.
At most MAX_BAKES run at once; one that fails, crashes or runs past
BAKE_TIMEOUT_S is a message to the user, never the server's end.
"""
from __future__ import annotations

import asyncio
import json
import logging
import os
import sys
from pathlib import Path
from typing import Optional

from lsprotocol import types as T

from matc.frontend import ast as A

COMMAND = "matc.bakePreview"
#: The preview's width and height in pixels.
PREVIEW_SIZE = 64
BAKE_TIMEOUT_S = 120.0
MAX_BAKES = 2
log = logging.getLogger("matc.lsp")

try:        # blake2b without hashlib, as the lint cache does (hashlib loads OpenSSL)
    from _blake2 import blake2b
except ImportError:
    from hashlib import blake2b


def preview_dir() -> Optional[Path]:
    from matc.project.cache import cache_dir
    root = cache_dir()
    return root / "previews" if root is not None else None


def _digest(*parts: str) -> str:
    return blake2b("\0".join(parts).encode("utf-8", "surrogatepass"), digest_size=8).hexdigest()


def _prefix(path: str, material: str) -> str:
    return _digest(os.path.realpath(path), material)


def preview_file(path: str, material: str, text: str) -> Optional[Path]:
    """Where the preview of ``material`` of the document ``path`` baked from
    ``text`` (the material's text alone) is, or would be; None without a cache directory."""
    d = preview_dir()
    return d / f"{_prefix(path, material)}-{_digest(text)}.png" if d is not None else None


def code_lenses(index, lines, uri: str) -> list[T.CodeLens]:
    """A lens on each material's name that bakes its preview."""
    return [T.CodeLens(lines.range(item.name_span), T.Command(
                "bake a preview", COMMAND, tooltip=f"matc: a {PREVIEW_SIZE}x{PREVIEW_SIZE} preview of "
                f"'{item.name}', shown by its hover", arguments=[uri, item.name]))
            for item in (index.module.items if index.module else ()) if isinstance(item, A.MaterialDecl)]


def with_image(hover: Optional[T.Hover], path: str, material: str, text: str) -> Optional[T.Hover]:
    """A material's hover, with its preview where one of this text exists."""
    from matc.lsp.features import uri_of
    png = preview_file(path, material, text)
    if hover is None or png is None or not png.is_file():
        return hover
    image = f"![preview of {material}]({uri_of(str(png))})"
    return T.Hover(T.MarkupContent(T.MarkupKind.Markdown, f"{hover.contents.value}\n\n{image}"), hover.range)


class Baker:
    """The bakes in progress: at most MAX_BAKES processes at once."""

    def __init__(self):
        self._slots: Optional[asyncio.Semaphore] = None     # made on the server's event loop

    async def bake(self, text: str, path: str, material: str, in_server) -> tuple[Optional[Path], Optional[str]]:
        """(the preview written, None) or (None, why not); ``in_server`` (an
        awaitable function of the job) bakes where no process can be started."""
        out = preview_file(path, material, text)
        if out is None:
            return None, "there is no cache directory to write it in (set MATC_CACHE_DIR)"
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            return None, f"cannot make {out.parent}: {e.strerror or e}"
        job = {"text": text, "path": path, "material": material, "out": str(out), "size": PREVIEW_SIZE}
        if self._slots is None:
            self._slots = asyncio.Semaphore(MAX_BAKES)
        async with self._slots:
            reply = await _run(job, in_server)
        if "error" in reply:
            return None, str(reply["error"])
        _remove_older(out)
        return out, None


async def _run(job: dict, in_server) -> dict:
    """The worker's reply to ``job``, from a process of its own."""
    try:
        proc = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "matc.lsp.preview_worker", stdin=asyncio.subprocess.PIPE,
            stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
    except OSError as e:
        log.warning("no preview process (%s): the preview is baked in the server", e)
        return await in_server(job)
    try:
        out, err = await asyncio.wait_for(proc.communicate(json.dumps(job).encode()), BAKE_TIMEOUT_S)
    except asyncio.TimeoutError:
        _kill(proc)
        return {"error": f"the preview took more than {BAKE_TIMEOUT_S:g} s and was stopped"}
    except asyncio.CancelledError:
        _kill(proc)
        raise
    if err:
        log.info("preview process: %s", err.decode("utf-8", "replace").strip())
    try:
        reply = json.loads(out.decode("utf-8").strip().splitlines()[-1])
    except (ValueError, IndexError):
        reply = None
    if not isinstance(reply, dict) or not ("ok" in reply or "error" in reply):
        return {"error": f"the preview process ended without an answer (exit status {proc.returncode})"}
    return reply


def _remove_older(out: Path):
    """The material's other previews (of older texts) removed."""
    prefix = out.name.split("-")[0] + "-"
    for old in out.parent.glob(prefix + "*.png"):
        if old.name != out.name:
            try:
                old.unlink()
            except OSError:
                pass


def _kill(proc):
    try:
        proc.kill()
    except ProcessLookupError:
        pass
