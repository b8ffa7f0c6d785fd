"""matc lsp: the Language Server Protocol server, over standard input and output."""
from __future__ import annotations

import click


@click.command("lsp")
@click.option("--stdio", is_flag=True, help="Talk over standard input and output (the default and only way; "
                                            "accepted because editors pass it).")
def command(stdio):
    """Serve editors: diagnostics as you type (matc lint's), formatting (matc
    fmt's), hover, go to definition, references, rename, completion, symbols,
    folding and quick fixes, over the Language Server Protocol on standard
    input and output.  Needs the `lsp` extra: pip install 'matc[lsp]'.

    Exit status: 0 when the client ends the session (shutdown, then exit),
    1 when the input ends or exit comes before a shutdown, or the input
    cannot be read as messages any more, 2 when the server cannot start.
    """
    from matc.lsp import serve
    serve()
