"""matc lsp's material previews (matc.lsp.preview), end to end: a code lens on
each material runs matc.bakePreview, which writes a small PNG into matc's cache
directory, and the material's hover shows it."""
from __future__ import annotations

import asyncio
import os
import sys
from pathlib import Path

import pytest

pytest_lsp = pytest.importorskip("pytest_lsp")
from lsprotocol import types as T  # noqa: E402
from pygls.uris import from_fs_path, to_fs_path  # noqa: E402
from pytest_lsp import ClientServerConfig  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
# a server of its own (its cache directory is the test's), and a bake takes seconds
pytestmark = [pytest.mark.asyncio, pytest.mark.slow]
TEXT = ('\nmaterial lit {\n    n = noise(perlin, view() * 4)\n'
        '    output color(front: n * light(direct_and_ambient))\n}\n\n'
        'material broken {\n    output color(front: texture(7, geometry("map_u", "map_v", "")))\n}\n')
WAIT_S = 120


async def started(cache: Path):
    config = ClientServerConfig(server_command=[sys.executable, "-m", "matc", "lsp"],
                                server_env={**os.environ, "PYTHONPATH": str(ROOT), "MATC_CACHE_DIR": str(cache)})
    client = await config.start()
    await client.initialize_session(T.InitializeParams(capabilities=pytest_lsp.client_capabilities(
        "visual-studio-code")))
    return client


async def test_a_code_lens_bakes_a_preview_that_the_hover_then_shows(tmp_path):
    doc_path = tmp_path / "project" / "two.mat"
    doc_path.parent.mkdir()
    doc_path.write_text(TEXT)
    doc = from_fs_path(str(doc_path))
    client = await started(tmp_path / "cache")
    try:
        client.text_document_did_open(T.DidOpenTextDocumentParams(T.TextDocumentItem(doc, "matc", 1, TEXT)))
        lenses = await client.text_document_code_lens_async(T.CodeLensParams(T.TextDocumentIdentifier(doc)))
        assert [(c.range.start.line, c.command.command, list(c.command.arguments)) for c in lenses] == \
            [(1, "matc.bakePreview", [doc, "lit"]), (6, "matc.bakePreview", [doc, "broken"])]
        hover = T.HoverParams(T.TextDocumentIdentifier(doc), T.Position(1, 10))
        assert "![preview" not in (await client.text_document_hover_async(hover)).contents.value
        # the bake runs in a process of its own: the server answers meanwhile
        bake = asyncio.ensure_future(client.workspace_execute_command_async(T.ExecuteCommandParams(
            lenses[0].command.command, list(lenses[0].command.arguments))))
        meanwhile = await client.text_document_hover_async(T.HoverParams(T.TextDocumentIdentifier(doc),
                                                                          T.Position(2, 5)))
        assert "proven range" in meanwhile.contents.value
        got = await asyncio.wait_for(bake, WAIT_S)
        png = Path(got["path"])
        assert png.parent == tmp_path / "cache" / "previews" and png.suffix == ".png"
        assert _size(png) == (64, 64)
        assert sorted(p.name for p in doc_path.parent.iterdir()) == ["two.mat"]      # nothing beside the file
        shown = (await client.text_document_hover_async(hover)).contents.value
        assert f"![preview of lit]({got['uri']})" in shown and Path(to_fs_path(got["uri"])) == png
        # a failure is a message (where and why), and the server goes on
        assert await client.workspace_execute_command_async(T.ExecuteCommandParams(
            "matc.bakePreview", [doc, "broken"])) is None
        message = await _message(client, "broken")
        assert message.type == T.MessageType.Error and "two.mat:8:" in message.message and "E700" in message.message
        assert await client.workspace_execute_command_async(T.ExecuteCommandParams(
            "matc.bakePreview", [doc, "nothing"])) is None
        assert "no material 'nothing'" in (await _message(client, "nothing")).message
        with pytest.raises(Exception, match="URI and a material"):
            await client.workspace_execute_command_async(T.ExecuteCommandParams("matc.bakePreview", [doc]))
        # an edit of the material: the hover no longer shows the preview of the old text
        client.text_document_did_change(T.DidChangeTextDocumentParams(
            T.VersionedTextDocumentIdentifier(version=2, uri=doc),
            [T.TextDocumentContentChangePartial(range=T.Range(T.Position(2, 31), T.Position(2, 32)), text="8")]))
        assert "![preview" not in (await client.text_document_hover_async(hover)).contents.value
        again = await client.workspace_execute_command_async(T.ExecuteCommandParams(
            "matc.bakePreview", [doc, "lit"]))
        assert again["path"] != got["path"] and not png.exists()     # one preview per material is kept
        assert len(list((tmp_path / "cache" / "previews").iterdir())) == 1
    finally:
        await client.shutdown_session()
        await client.stop()


async def _message(client, about: str) -> T.ShowMessageParams:
    """The window/showMessage that names ``about`` (the server sends it
    before the command's response, so it has come)."""
    return next(got for got in client.messages if f"'{about}'" in got.message)


def _size(png: Path) -> tuple[int, int]:
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
