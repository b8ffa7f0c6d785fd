"""What matc push, watch and pull share: --server and --timeout, compiling
the inputs, and opening a session with credentials from matc.verse.credentials."""
from __future__ import annotations

import click

from matc.commands.common import show


class ServerAddress(click.ParamType):
    """HOST[:PORT]; an IPv6 address in brackets ([::1]:4950)."""
    name = "HOST[:PORT]"

    def convert(self, value, param, ctx):
        from matc.verse import DEFAULT_PORT
        if isinstance(value, tuple):
            return value
        text = str(value).strip()
        host, port = text, DEFAULT_PORT
        if text.startswith("["):
            host, _, rest = text[1:].partition("]")
            if rest:
                if not rest.startswith(":"):
                    self.fail(f"{value!r} is not HOST[:PORT]", param, ctx)
                port = rest[1:]
        elif text.count(":") == 1:
            host, port = text.split(":")
        try:
            port = int(port)
        except ValueError:
            self.fail(f"{value!r}: the port is not a number", param, ctx)
        if not host or not 0 < port < 65536:
            self.fail(f"{value!r} is not HOST[:PORT] with a port from 1 to 65535", param, ctx)
        return host, port


def server_options(f):
    f = click.option("--timeout", type=click.FloatRange(0.1, 3600), default=5.0, show_default=True,
                     help="Seconds to wait for the server to answer (connect, each reply) before giving up (exit 2).")(f)
    f = click.option("--server", "server", type=ServerAddress(), required=True,
                     help="The Verse server, HOST[:PORT] (port 4950 by default).  The name and password come "
                          "from $MATC_VERSE_USER/$MATC_VERSE_PASSWORD, the config file or a prompt "
                          "(matc-push(1)), never from the command line.")(f)
    return f


def open_session(server, timeout):
    """A logged-in matc.verse.Session; VerseError (a MatcError, exit 2) otherwise."""
    from matc.verse import connect
    from matc.verse.credentials import credentials
    host, port = server
    user, password = credentials(f"{host}:{port}")
    return connect(host, port, user=user, password=password, timeout=timeout)


def compile_materials(files, color="auto", quiet=False):
    """The checked, optimised Program of ``files``, or None after showing why (exit 1)."""
    from matc import api
    from matc.diagnostics import Severity
    res = api.compile(list(files), target="bytes")
    show(res.diagnostics, color, Severity.ERROR if quiet else Severity.NOTE)
    if res.program is None or res.output is None:
        return None, res.diagnostics
    return res.program, res.diagnostics
