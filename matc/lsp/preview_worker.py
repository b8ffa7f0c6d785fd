"""The process that bakes a material preview for the language server:
``python -m matc.lsp.preview_worker`` reads one JSON job on standard input
(text, path, material, out, size) and answers one JSON line: ``{"ok": true}``
once ``out`` is written, or ``{"error": "..."}`` saying why it is not.

A process of its own, one per bake: the bake loads numpy and OpenImageIO and
takes seconds, and the server answers meanwhile (matc.lsp.preview); a bake
that crashes ends this process, not the server.
"""
from __future__ import annotations

import json
import os
import sys

#: The most findings a failed bake's message quotes.
SHOWN = 3


def bake(job: dict) -> dict:
    """matc preview's image of the job's material (the run layer's preview,
    matc.api.render_preview), written to ``job["out"]``."""
    from matc.api import PreviewSettings, Source, render_preview
    got = render_preview(Source(job["text"], job["path"]), job["out"], material=job["material"],
                         settings=PreviewSettings(size=int(job["size"])))
    if got.ok and os.path.isfile(job["out"]):
        return {"ok": True}
    return {"error": problem(got.diagnostics)}


def problem(diags) -> str:
    """A failed bake's errors, a line each: where (file:line:col), what, the code."""
    from matc.diagnostics import Severity
    errors = [d for d in diags if d.level >= Severity.ERROR] or list(diags)
    lines = [(f"{d.span}: " if d.span else "") + f"{d.message} [{d.code}]" for d in errors[:SHOWN]]
    if len(errors) > SHOWN:
        lines.append(f"and {len(errors) - SHOWN} more")
    return "\n".join(lines) or "nothing was written"


def main() -> int:
    # The reply goes to a handle of its own: anything printed meanwhile (a
    # library's warning) goes to standard error and cannot corrupt it.
    out = os.fdopen(os.dup(sys.stdout.fileno()), "w", encoding="utf-8")
    sys.stdout = sys.stderr
    try:
        job = json.loads(sys.stdin.buffer.read().decode("utf-8"))
        reply = bake(job)
    except Exception as e:          # the server shows it; the traceback goes to standard error
        import traceback
        traceback.print_exc()
        reply = {"error": f"the preview failed: {type(e).__name__}: {e}"}
    out.write(json.dumps(reply) + "\n")
    out.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
