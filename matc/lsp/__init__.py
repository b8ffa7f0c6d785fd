"""The language server (``matc lsp``): matc's front end, lint and formatter for editors."""
from __future__ import annotations


def serve() -> None:
    """Run the server on standard input and output; without pygls or
    lsprotocol (the ``lsp`` extra), a MatcError (E901) that says what to install."""
    try:
        from matc.lsp.server import serve as run
    except ImportError as e:
        from matc.diagnostics import MatcError, diag
        raise MatcError([diag("E901", f"matc lsp needs pygls and lsprotocol ({e.name} is missing): "
                                      "pip install 'matc[lsp]'")]) from None
    run()
