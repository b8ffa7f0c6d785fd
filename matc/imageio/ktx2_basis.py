"""The second .ktx2 encoder (matc.imageio.ktx2 prefers pyktx where it is
importable): Binomial's own Basis Universal encoder and transcoder, the
Emscripten builds in Basis Universal's repository (webgl/encoder,
webgl/transcoder) as the npm package ``@loaders.gl/textures`` ships them
unmodified (its dist/libs, with their SHA-256s in its README), run by Node.js
through ``basis_ktx2.cjs`` beside this module.

Found, in this order: the directory ``MATC_BASIS_DIR`` names (the package's
folder or the dist/libs inside it; set and wrong is an error, not a reason to
look elsewhere), then the package in npm's global folder (``npm install -g
@loaders.gl/textures@4.5.4``; ``npm root -g`` says where that is).

One node serves a process (:class:`_Server`: started at its first .ktx2,
ended at its exit), so Basis Universal's tables are made once a run.  The
pixels and the file go through pipes: node reads the levels on its standard
input and answers the encoded levels on its standard output; the writer puts
the file in the output's temporary file (matc.system.atomic renames it).
node opens nothing but the package's scripts and wasm, writes no file, and a
failure leaves nothing.  The encoder's JavaScript interface takes neither
mip levels nor key/value pairs: each of matc's levels is encoded on its own
(UASTC and its Zstandard supercompression are per level, so a level's bytes
are what one encode of the whole chain would hold), and :func:`container`
puts them in one KTX 2.0 file with matc's pairs: the first level's header
and data format descriptor, a level index, the pairs, the levels smallest
first (the specification's order).  ktx-parse, which the package depends on,
is not used for that: its 0.7.1 writes a pair's length as its low byte alone
(a uint32 array copied into bytes element by element), and matc's settings
are longer than 255 bytes.  The WebAssembly build runs on one thread.
"""
from __future__ import annotations

import atexit
import contextlib
import functools
import json
import os
import shutil
import struct
import subprocess
import tempfile
import threading
from pathlib import Path
from typing import Optional

import numpy as np

ENV = "MATC_BASIS_DIR"
PACKAGE = "@loaders.gl/textures"
PINNED = "4.5.4"            # the version .ci/test installs and the tests were run with
INSTALL = f"npm install -g {PACKAGE}@{PINNED}"
SCRIPT = Path(__file__).with_name("basis_ktx2.cjs")
FILES = ("basis_encoder.js", "basis_encoder.wasm", "basis_transcoder.js", "basis_transcoder.wasm")
#: The texels of one level the WebAssembly encoder takes (basis_wrappers.cpp's
#: BASISU_ENCODER_MAX_SOURCE_IMAGE_PIXELS_HIGHER_LIMIT in its 32-bit build).
MAX_TEXELS = 12 << 20


def _libs_in(folder: Path) -> Optional[Path]:
    for libs in (folder, folder / "dist" / "libs"):
        if all((libs / f).is_file() for f in FILES):
            return libs
    return None


@functools.lru_cache(maxsize=None)
def _global_root() -> Optional[Path]:
    npm = shutil.which("npm")
    if npm is None:
        return None
    try:
        r = subprocess.run([npm, "root", "-g"], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.SubprocessError):
        return None
    return Path(r.stdout.strip()) if r.returncode == 0 and r.stdout.strip() else None


@functools.lru_cache(maxsize=None)
def _find(named: Optional[str]) -> tuple:
    """(node, the dist/libs folder) or (None, why not)."""
    node = shutil.which("node")
    if node is None:
        return None, "node (Node.js) is not on PATH"
    if named:
        libs = _libs_in(Path(named).absolute())            # node may be started from another directory
        return (node, libs) if libs else (None, f"{ENV}={named} holds no {PACKAGE} (dist/libs/{FILES[0]} ...)")
    root = _global_root()
    libs = _libs_in(root / PACKAGE) if root else None
    return (node, libs) if libs else (None, f"{PACKAGE} is not in npm's global folder and {ENV} is not set")


def find() -> tuple:
    """(node, libs) where the encoder can run, else (None, the reason)."""
    return _find(os.environ.get(ENV) or None)


class _Server:
    """One node running basis_ktx2.cjs for this process: Basis Universal's
    tables are made once a run (~0.6 s of CPU), not once a file.  Requests go
    one at a time (a lock); its error output goes to an unnamed temporary file
    (read when it dies, never a pipe that could fill)."""

    def __init__(self, node: str, libs: Path):
        self.key = (node, str(libs))
        self.err = tempfile.TemporaryFile()
        try:
            self.proc = subprocess.Popen([node, str(SCRIPT), str(libs)], stdin=subprocess.PIPE,
                                         stdout=subprocess.PIPE, stderr=self.err)
        except OSError as e:
            self.err.close()
            raise RuntimeError(f"node could not be run: {e.strerror or e}") from None
        self.pid, self.lock = os.getpid(), threading.Lock()

    def ask(self, mode: str, data: bytes) -> bytes:
        with self.lock:
            try:
                self.proc.stdin.write(mode.encode() + struct.pack("<I", len(data)) + data)
                self.proc.stdin.flush()
                head = self.proc.stdout.read(5)
                status, n = struct.unpack("<BI", head) if len(head) == 5 else (2, 0)
                answer = self.proc.stdout.read(n)
            except OSError:
                status, answer = 2, b""
            except BaseException:               # a signal mid-request: what node answers later is no one's
                self.close(kill=True)
                raise
        if status == 0 and len(answer) == n:
            return answer
        if status == 1:
            raise RuntimeError(f"Basis Universal ({PACKAGE}): {answer.decode('utf-8', 'replace')}")
        self.err.seek(0)
        said = self.err.read().decode("utf-8", "replace").strip().splitlines()
        self.close()
        raise RuntimeError(f"Basis Universal ({PACKAGE}) under node ended: {said[-1] if said else 'no message'}")

    def close(self, kill: bool = False) -> None:
        if _SERVERS.get(self.key) is self:
            del _SERVERS[self.key]
        with contextlib.suppress(OSError):
            self.proc.stdin.close()
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(timeout=0 if kill else 30)          # it ends at the end of its input
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self.err.close()


_SERVERS: dict = {}
_SERVERS_LOCK = threading.Lock()


def _server(node: str, libs: Path) -> _Server:
    """This process's server for (node, libs); a forked child starts its own."""
    key = (node, str(libs))
    with _SERVERS_LOCK:
        got = _SERVERS.get(key)
        if got is None or got.pid != os.getpid() or got.proc.poll() is not None:
            got = _SERVERS[key] = _Server(node, libs)
        return got


@atexit.register
def _close_servers() -> None:
    for server in list(_SERVERS.values()):
        if server.pid == os.getpid():
            server.close()


def _run(node: str, libs: Path, mode: str, data: bytes) -> bytes:
    """What the server answers to ``data`` in ``mode`` ("e", "d"); RuntimeError where it fails."""
    return _server(node, libs).ask(mode, data)


def rgba(level: np.ndarray) -> np.ndarray:
    """(H, W, C) uint8 -> (H, W, 4): one channel grey (R = G = B, what a
    one-channel UASTC file decodes to), two grey and alpha; alpha 255 where
    there is none."""
    h, w, c = level.shape
    out = np.full((h, w, 4), 255, np.uint8)
    out[..., :3] = level[..., :1] if c < 3 else level[..., :3]
    if c in (2, 4):
        out[..., 3] = level[..., c - 1]
    return out


KTX2_ID = b"\xabKTX 20\xbb\r\n\x1a\n"


def _level_of(one: bytes) -> tuple:
    """(header fields, DFD, the level's bytes, its uncompressed length) of a one-level .ktx2."""
    fields = struct.unpack_from("<9I", one, 12)
    dfd_off, dfd_len = struct.unpack_from("<2I", one, 48)
    off, length, raw = struct.unpack_from("<3Q", one, 80)
    return fields, one[dfd_off:dfd_off + dfd_len], one[off:off + length], raw


def _pair(key: str, value: str) -> bytes:
    kv = key.encode("utf-8") + b"\0" + value.encode("utf-8") + b"\0"
    return struct.pack("<I", len(kv)) + kv + b"\0" * (-len(kv) % 4)


def container(levels: list, key_values: dict) -> bytes:
    """One .ktx2 of one-level .ktx2 files (base first) and ``key_values``
    (str -> str, written NUL-terminated in the order of their keys' bytes)."""
    parts = [_level_of(one) for one in levels]
    (vk, type_size, w, h, *_rest, scheme), dfd = parts[0][0], parts[0][1]
    kvd = b"".join(_pair(k, key_values[k]) for k in sorted(key_values, key=lambda k: k.encode("utf-8")))
    dfd_off = len(KTX2_ID) + 68 + 24 * len(parts)
    pos, offsets = dfd_off + len(dfd) + len(kvd), {}
    for i in reversed(range(len(parts))):           # supercompressed levels need no alignment
        offsets[i], pos = pos, pos + len(parts[i][2])
    header = struct.pack("<9I4I2Q", vk, type_size, w, h, 0, 0, 1, len(parts), scheme,
                         dfd_off, len(dfd), dfd_off + len(dfd), len(kvd), 0, 0)
    index = b"".join(struct.pack("<3Q", offsets[i], len(p[2]), p[3]) for i, p in enumerate(parts))
    return b"".join([KTX2_ID, header, index, dfd, kvd, *(parts[i][2] for i in reversed(range(len(parts))))])


def _split(out: bytes) -> list:
    files, off = [], 0
    while off < len(out):
        n = struct.unpack_from("<I", out, off)[0]
        files.append(out[off + 4:off + 4 + n])
        off += 4 + n
    return files


def key_values(data: bytes) -> dict:
    """A .ktx2's key/value pairs, str -> bytes (as stored: a string's NUL kept)."""
    kvd_off, kvd_len = struct.unpack_from("<2I", data, 56)
    out, off = {}, kvd_off
    while off < kvd_off + kvd_len:
        n = struct.unpack_from("<I", data, off)[0]
        key, _, value = data[off + 4:off + 4 + n].partition(b"\0")
        out[key.decode("utf-8")] = value
        off += 4 + n + -n % 4
    return out


def encode_levels(levels: list, srgb: bool, uastc_flags: int, etc1s: bool = False) -> list:
    """A one-level .ktx2 of each of ``levels`` (8-bit (H, W, C), base first):
    UASTC with ``uastc_flags`` then Zstandard (``etc1s``: ETC1S, BasisLZ, as
    libktx's defaults, for bench/bench_ktx2.py), the DFD's transfer function
    sRGB or linear.  RuntimeError where it fails."""
    node, libs = find()
    if node is None:
        raise RuntimeError(libs)
    alpha = levels[0].shape[2] in (2, 4)
    head = json.dumps({"srgb": srgb, "alpha": alpha, "uastcFlags": uastc_flags, "etc1s": etc1s,
                       "levels": [[lv.shape[1], lv.shape[0]] for lv in levels]}).encode()
    return _split(_run(node, libs, "e", b"".join([struct.pack("<I", len(head)), head,
                                                  *(rgba(lv).tobytes() for lv in levels)])))


def encode(levels: list, srgb: bool, pairs: dict, writer: str, uastc_flags: int) -> bytes:
    """The .ktx2 of ``levels`` (encode_levels' UASTC, in one container) with
    ``pairs`` (str -> str) and KTXwriter ``writer``.  RuntimeError where it fails."""
    return container(encode_levels(levels, srgb, uastc_flags), {**pairs, "KTXwriter": writer})


def read_back(data: bytes) -> tuple:
    """(facts, levels) of a .ktx2's bytes, through Basis Universal's transcoder:
    facts a dict (width, height, levels, uastc, transfer: the DFD's transfer
    function, as the transcoder reads them), levels each (H, W, 4)
    uint8 RGBA, base first.  For checks: the tests and bench/bench_ktx2.py."""
    node, libs = find()
    if node is None:
        raise RuntimeError(libs)
    out = _run(node, libs, "d", data)
    n = struct.unpack("<I", out[:4])[0]
    facts = json.loads(out[4:4 + n])
    levels, off = [], 4 + n
    for i in range(facts["levels"]):
        w, h = max(1, facts["width"] >> i), max(1, facts["height"] >> i)
        levels.append(np.frombuffer(out, np.uint8, w * h * 4, off).reshape(h, w, 4))
        off += w * h * 4
    return facts, levels
