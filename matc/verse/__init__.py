"""matc's Verse client: a live session with a Verse server (protocol release 6).

``matc.verse.connect(host, port=4950, user=..., password=..., timeout=5.0)``
returns a :class:`~matc.verse.session.Session` (a context manager that sends
connect_terminate on the way out); matc push, watch and pull use it.

Modules: crypto (RSA-512 and the XOR stream), codec (system commands and
the split of a datagram into commands; material commands are
matc.backends.wire's and matc.readers.wire's), handshake (the connect),
packets (ids, ACK/NAK, resend queue), transport (the socket and its send
and receive loops), session (material nodes and their mirrors), sync
(which fragment ids to send and the push loop), credentials (where the name
and password come from).  Standard library only.
"""
from matc.verse.session import MaterialNode, Session, connect
from matc.verse.transport import DEFAULT_PORT, VerseError

__all__ = ["DEFAULT_PORT", "MaterialNode", "Session", "VerseError", "connect"]
