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
#: Texels one bitmap may declare (a VML bitmap node; an image bound by --bitmap,
#: a scene file or a bitmaps/ folder, checked from its header: 4 GiB of RGBA
#: float at this size).
MAX_BITMAP_TEXELS = 1 << 28
#: Texels of an image environment (--environment image:FILE): it is held
#: whole as float32 (384 MiB of RGB at 8192 x 4096), whatever its file's size.
MAX_ENVIRONMENT_TEXELS = 8192 * 4096
#: Pixels one bake, preview or bench image may have (width x height).
MAX_IMAGE_PIXELS = 1 << 30
#: Pixels along one side of a bake (libpng refuses sides above 1,000,000).
MAX_IMAGE_SIDE = 1 << 16
#: Samples per pixel a bake or preview may ask for (a square: 32 x 32).
MAX_SAMPLES = 1024
#: Samples in one pixel row (width x samples per pixel).  A bake is evaluated
#: in bands of whole rows, so this bounds the memory of any accepted bake:
#: measured, a band of this many points of the stdlib marble peaks at about
#: 120 MB with two threads (2^20 points: 454 MB).
MAX_ROW_SAMPLES = 1 << 18
#: Side of a preview, which holds its whole image (float64 RGB, 24 bytes a
#: pixel: 400 MB at this size).
MAX_PREVIEW_SIZE = 4096
#: Width of a contact sheet (matc preview --sheet): it is written a row of
#: tiles at a time, each row held whole as display values (3 bytes a pixel:
#: 220 MiB for a row of 4096-pixel tiles at this width) besides one preview.
MAX_SHEET_WIDTH = 16384
#: Frames of an animated preview (matc preview --frames): each is a whole preview.
MAX_PREVIEW_FRAMES = 600
#: Longest diagnostic message shown (it may quote a path or a list of them).
MAX_MESSAGE_CHARS = 1000
#: Notes shown under one diagnostic (the rest are counted).
MAX_NOTES_SHOWN = 10
#: Diagnostics of one code shown for one file; the rest are counted in one
#: note.  50 is more of one finding than any real file has (the stdlib and the
#: test corpus have at most a handful), and keeps one code of one file under
#: ~50 KB of report in any format, so a hostile file (250 unlinked outputs,
#: 1,000 duplicate ids) cannot make megabytes of diagnostics.
MAX_DIAGNOSTICS_PER_CODE = 50
#: Longest import name (the whole quoted path); NAME_MAX is 255 on most systems.
MAX_IMPORT_NAME_CHARS = 255
#: A matc temporary file (".NAME.matc-tmp-PID-RANDOM.EXT") unchanged for this
#: long is a leftover of a killed run even when its process id is in use again.
STALE_TEMP_SECONDS = 3600
#: Texel values (texels x layers) the bitmap nodes of one VML file may declare
#: together: bake and import turn them into float32 images (1 GiB at most).
MAX_VML_BITMAP_VALUES = 1 << 28
#: Fragment ids a VML diagnostic lists when it says which a material has.
MAX_LISTED_IDS = 20
#: Nesting of arrays and objects in a JSON input (matc JSON, scene files).  A
#: real document nests five levels; the bound keeps every JSON reader off
#: Python's recursion limit (json.loads recurses, in C).
MAX_JSON_DEPTH = 64
