"""The server's stdio loop: frames from matc.lsp.framing, handed to pygls's
protocol, with every request answered.

pygls's own loop drops what it cannot read: a body that is not JSON, a
request whose params do not fit its method (hover with a string for params),
a request after shutdown.  Here each of those gets an error response (-32700,
-32602, -32600) with the request's id, so no client waits for ever.
"""
from __future__ import annotations

import asyncio
import logging
from concurrent.futures import ThreadPoolExecutor

from lsprotocol import types as T
from pygls.exceptions import JsonRpcException

from matc.lsp.framing import FrameReader

log = logging.getLogger("matc.lsp")
PARSE_ERROR, INVALID_REQUEST, INTERNAL_ERROR = -32700, -32600, -32603


def error_response(protocol, msg_id, code: int, message: str):
    # a dict, not pygls's ResponseErrorMessage: its converter leaves out an id of null
    protocol._send_data({"jsonrpc": "2.0", "id": msg_id, "error": {"code": code, "message": message}})


def send_text(protocol, body: str):
    """A message already made JSON text, framed as pygls's _send_data frames
    the text it dumps (its Content-Length counts the encoded bytes, so a
    text that is not ASCII is framed right too)."""
    import inspect
    data = body.encode(protocol.CHARSET)
    header = f"Content-Length: {len(data)}\r\nContent-Type: {protocol.CONTENT_TYPE}; charset={protocol.CHARSET}\r\n\r\n"
    got = protocol.writer.write(header.encode("ascii") + data)
    if inspect.isawaitable(got):
        asyncio.ensure_future(got)


def say(server, text: str, level=T.MessageType.Warning):
    """One log line for the client and one on standard error."""
    log.warning("%s", text)
    try:
        server.window_log_message(T.LogMessageParams(level, f"matc lsp: {text}"))
    except Exception:       # the client is gone: standard error has it
        pass


def utf16_only(initialize: dict) -> None:
    """Leave out the position encodings the client offers, so that pygls
    settles on UTF-16, the protocol's default that every client supports:
    the server's positions are UTF-16 (matc.lsp.features.Lines), and pygls
    picking the client's first choice (Neovim's is UTF-8) put its edits and
    matc's ranges in two encodings."""
    general = initialize.get("params")
    for key in ("capabilities", "general"):
        general = general.get(key) if isinstance(general, dict) else None
    if isinstance(general, dict):
        general.pop("positionEncodings", None)


def dispatch(server, value) -> None:
    """Hand one JSON value to pygls, answering what it would leave unanswered."""
    protocol = server.protocol
    if not isinstance(value, dict):
        error_response(protocol, None, INVALID_REQUEST, "a message must be a JSON object")
        return
    msg_id, method = value.get("id"), value.get("method")
    is_request = "id" in value and isinstance(method, str)
    if value.get("jsonrpc") != "2.0":
        if is_request:
            error_response(protocol, msg_id, INVALID_REQUEST, 'a message must say "jsonrpc": "2.0"')
        return
    # pygls drops a request after shutdown without a word (private flag: pygls has no other)
    if is_request and protocol._shutdown and method != T.EXIT:
        error_response(protocol, msg_id, INVALID_REQUEST, "the server is shut down")
        return
    if method == T.INITIALIZE:
        utf16_only(value)
    try:
        message = protocol.structure_message(value)
    except JsonRpcException as e:
        if is_request:
            err = e.to_response_error()
            error_response(protocol, msg_id, err.code, f"{method}: the params do not fit the method")
        else:
            say(server, f"{method or 'a notification'} ignored: its params do not fit the method")
        return
    protocol.handle_message(message)


async def pump(server, reader: FrameReader) -> int:
    """Read and dispatch until the client says exit (its exit code) or the
    input ends (0 after a shutdown, 1 before one, as the protocol says)."""
    loop = asyncio.get_running_loop()
    # not shut down at the end: its thread may be blocked on standard input (serve ends with os._exit)
    reading = ThreadPoolExecutor(1, thread_name_prefix="matc-lsp-read")
    while True:
        frame = await loop.run_in_executor(reading, reader.read)
        if frame is None:
            if reader.end_reason:
                say(server, f"stopping: {reader.end_reason}", T.MessageType.Error)
            return 0 if server.protocol._shutdown and not reader.end_reason else 1
        if frame.notes:
            say(server, "malformed input: " + "; ".join(frame.notes) + " (recovered)")
        if frame.invalid is not None:
            error_response(server.protocol, frame.invalid.id, PARSE_ERROR, frame.invalid.reason)
            continue
        try:
            dispatch(server, frame.value)
        except SystemExit as e:     # pygls's exit handler
            return e.code if isinstance(e.code, int) else 0
        except Exception:
            log.exception("a message could not be handled")
            value = frame.value
            if isinstance(value, dict) and "id" in value and isinstance(value.get("method"), str):
                error_response(server.protocol, value["id"], INTERNAL_ERROR, "the request could not be handled")
        await asyncio.sleep(0)      # let the handlers it started run before the next read
