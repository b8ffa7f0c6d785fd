"""Basis Universal's two codecs on matc's own maps: why .ktx2 outputs are UASTC.

    python bench/bench_ktx2.py [--size 256] [--materials marble brick wood terrain] [--levels 1 2]

Needs an encoder matc writes .ktx2 with: pyktx (pip install 'matc[ktx]'), else Basis Universal's
own under node (npm @loaders.gl/textures, matc.imageio.ktx2_basis); it says which.  For each material
it bakes the albedo and normal maps to 8-bit PNG, then encodes each as ETC1S (libktx's default quality
128, effort 2) and as UASTC at each --levels (then Zstandard, as matc writes them: level 10 through
libktx, Basis Universal's 6 through node), decodes the result with the same library and prints: the
file's bytes, the largest texel error (of 255), PSNR (dB) against the PNG, and the encoder's CPU
seconds (node's own, from /proc, where it encodes; its wall seconds where there is no /proc).  Then a
whole ``matc bake --map albedo`` to .ktx2 against the same bake to .png (seconds; CPU in this process,
which leaves node's out).  Prints numbers; asserts nothing.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

import matc  # noqa: E402

STDLIB = ROOT / "matc" / "data" / "stdlib_materials"


def encode(pyktx, px: np.ndarray, srgb: bool, uastc_level):
    """(bytes, largest error, PSNR, CPU seconds) of ``px`` (H, W, 3 uint8) through one codec
    (``uastc_level`` None: ETC1S); pyktx None: through Basis Universal under node."""
    got, size, cpu = (_through_libktx if pyktx else _through_node)(pyktx, px, srgb, uastc_level)
    diff = got[..., :3].astype(int) - px.astype(int)
    rmse = max(float(np.sqrt((diff ** 2).mean())), 1e-9)
    return size, int(np.abs(diff).max()), 20 * np.log10(255 / rmse), cpu


def _through_libktx(pyktx, px, srgb, uastc_level):
    h, w, _ = px.shape
    fmt = pyktx.VkFormat.VK_FORMAT_R8G8B8_SRGB if srgb else pyktx.VkFormat.VK_FORMAT_R8G8B8_UNORM
    tex = pyktx.KtxTexture2.create(pyktx.KtxTextureCreateInfo(None, w, h, 1, fmt), pyktx.KtxTextureCreateStorage.ALLOC)
    tex.set_image_from_memory(0, 0, 0, np.ascontiguousarray(px).tobytes())
    t0 = time.process_time()
    if uastc_level is None:
        tex.compress_basis(pyktx.KtxBasisParams(quality_level=128, compression_level=2))
    else:
        tex.compress_basis(pyktx.KtxBasisParams(uastc=True, uastc_flags=uastc_level))
        tex.deflate_zstd(10)
    cpu = time.process_time() - t0
    with tempfile.TemporaryDirectory() as d:
        path = str(Path(d) / "x.ktx2")
        tex.write_to_named_file(path)
        size = Path(path).stat().st_size
        back = pyktx.KtxTexture2.create_from_named_file(path)
        back.transcode_basis(pyktx.KtxTranscodeFmt.RGBA32)
        start = back.image_offset(0, 0, 0)
        got = np.frombuffer(back.data()[start:start + back.image_size(0)], np.uint8).reshape(h, w, 4)
    return got, size, cpu


def _node_cpu() -> float:
    """The CPU seconds of this process's node (matc.imageio.ktx2_basis's server); wall time without /proc."""
    from matc.imageio import ktx2_basis
    stat = Path(f"/proc/{ktx2_basis._server(*ktx2_basis.find()).proc.pid}/stat")
    if not stat.exists():
        return time.perf_counter()
    fields = stat.read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _through_node(_pyktx, px, srgb, uastc_level):
    from matc.imageio import ktx2_basis
    ktx2_basis.encode_levels([px[:4, :4]], srgb, 1)         # node started and its encoder loaded, not timed
    t0 = _node_cpu()
    one = ktx2_basis.encode_levels([px], srgb, uastc_level or 0, etc1s=uastc_level is None)[0]
    cpu = _node_cpu() - t0
    return ktx2_basis.read_back(one)[1][0], len(one), cpu


def codecs(pyktx, work: Path, names: list, size: int, levels: list) -> None:
    import OpenImageIO as oiio
    print(f"{'map':24s} {'codec':9s} {'bytes':>8s} {'max':>4s} {'PSNR':>6s} {'CPU s':>6s}")
    for name in names:
        res = matc.bake_set(str(STDLIB / f"{name}.mat"), str(work / "{material}_{map}.png"), maps=("albedo", "normal"),
                            settings=matc.BakeSettings(width=size, height=size, samples=4))
        if not res.ok:
            print(f"{name}: not baked", file=sys.stderr)
            continue
        for ts in res.sets:
            for m in ts.maps:
                px = np.asarray(oiio.ImageBuf(m.path).get_pixels(oiio.UINT8))
                for label, level in [("etc1s", None), *((f"uastc {lv}", lv) for lv in levels)]:
                    n, worst, psnr, cpu = encode(pyktx, px, m.role == "color", level)
                    print(f"{Path(m.path).name:24s} {label:9s} {n:8d} {worst:4d} {psnr:6.1f} {cpu:6.2f}")


def whole_bake(work: Path, size: int) -> None:
    wall, cpu = {}, {}
    for ext in ("png", "ktx2"):
        w0, c0 = time.perf_counter(), time.process_time()
        res = matc.bake_set(str(STDLIB / "marble.mat"), str(work / f"whole_{{map}}.{ext}"), maps=("albedo",),
                            settings=matc.BakeSettings(width=size, height=size, samples=1, engine="numpy"))
        wall[ext], cpu[ext] = time.perf_counter() - w0, time.process_time() - c0
        assert res.ok, res.diagnostics
    print(f"marble albedo {size}x{size}, samples 1: .png {wall['png']:.2f} s ({cpu['png']:.2f} s CPU in this "
          f"process), .ktx2 {wall['ktx2']:.2f} s ({cpu['ktx2']:.2f} s): {wall['ktx2'] / wall['png']:.2f}x the wall "
          "time")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--materials", nargs="*", default=["marble", "brick", "wood", "terrain"])
    ap.add_argument("--levels", nargs="*", type=int, default=[1, 2], help="UASTC levels, 0 (fastest) to 4")
    args = ap.parse_args(argv)
    from matc.diagnostics import MatcError
    from matc.imageio.ktx2 import require_encoder
    try:
        pyktx = require_encoder()
    except MatcError as e:
        print(f"bench_ktx2: {e.diagnostics[0].message}", file=sys.stderr)
        return 2
    print("encoder:", "libktx (pyktx)" if pyktx else "Basis Universal under node (matc.imageio.ktx2_basis)")
    with tempfile.TemporaryDirectory(prefix="matc-ktx2-") as d:
        codecs(pyktx, Path(d), args.materials, args.size, args.levels)
        whole_bake(Path(d), args.size)
    return 0


if __name__ == "__main__":
    sys.exit(main())
