"""Every size limit matc enforces, in one place, so the man pages, the
diagnostics and the robustness tests all name the same numbers.

A limit exists so that hostile or broken input gets a clear diagnostic
instead of exhausting memory or time; each is far above anything a real
material needs."""
from __future__ import annotations

#: Largest input file read as text (.mat source, matc JSON, scene files).
MAX_TEXT_BYTES = 16 * 1024 * 1024
#: Largest input file read as data (protocol byte streams, VML with bitmaps).
MAX_DATA_BYTES = 256 * 1024 * 1024
#: Longest excerpt of one source line that a diagnostic shows.
MAX_EXCERPT_CHARS = 160
#: Longest untrusted string (a name, a value, a path) shown inside a message.
MAX_SHOWN_CHARS = 200
#: Expression nesting the front end accepts (E109 beyond).
MAX_NESTING = 100_000
#: Texels one bitmap may declare (a VML bitmap node, a --bitmap image).
MAX_BITMAP_TEXELS = 1 << 28
#: Pixels one bake, preview or bench image may have (width x height).
MAX_IMAGE_PIXELS = 1 << 30
#: Samples per pixel a bake may ask for.
MAX_SAMPLES = 1024
#: Texel values (texels x layers) the bitmap nodes of one VML file may declare
#: together: bake and import turn them into float32 images (1 GiB at most).
MAX_VML_BITMAP_VALUES = 1 << 28
#: Fragment ids a VML diagnostic lists when it says which a material has.
MAX_LISTED_IDS = 20
