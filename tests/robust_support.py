"""What the robustness suite and the fuzzer share: running matc (cli_support) with
captured standard streams, the promises every run must keep (exit status,
no internal error, bounded and escaped output, no file touched but the
output), scratch-directory snapshots, and hostile files made in a scratch
directory (FIFOs, scratch device nodes, sparse huge files, odd names).

Nothing here writes outside the directory it is given; device nodes are made
with os.mknod in that directory, never opened under /dev."""
from __future__ import annotations

import contextlib
import hashlib
import os
import re
import stat
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import cli_support

ROOT = Path(__file__).resolve().parent.parent

#: Output a run may print, over both streams and every output file: a fixed
#: 64 KiB (help, usage, summaries, a bounded excerpt per diagnostic) plus 32
#: bytes per input byte.  Every legitimate output is linear in its input with
#: a small constant (JSON of a byte stream is ~10x, one diagnostic per ~20 input
#: bytes with a 160-character excerpt is ~25x); the failures this catches are
#: quadratic (a diagnostic that echoes the whole input per finding).
FIXED_OUTPUT_BYTES = 64 * 1024
OUTPUT_BYTES_PER_INPUT_BYTE = 32
#: What a compiled output (bytes, JSON, GLSL, imported source) may add per input
#: byte: one source byte can be one fragment (each '-' of '----x' is a
#: negation), and one fragment is ~47 bytes on the wire and ~200 in JSON or
#: GLSL.  Still linear; diagnostics on stderr keep the tighter bound above.
DATA_BYTES_PER_INPUT_BYTE = 256
#: Longest line a diagnostic may print: a message with a few shown values
#: (matc.limits.MAX_SHOWN_CHARS each) or an excerpt (MAX_EXCERPT_CHARS) is far
#: below; a source line echoed whole is not.
MAX_LINE_BYTES = 4096
#: What the capture keeps of a stream (it still counts everything written).
CAPTURE_BYTES = 1 << 20
#: Exit statuses matc may return.
STATUSES = (0, 1, 2)

_SGR = re.compile(rb"\x1b\[[0-9;]*m")          # --color always: the only escape matc may print
# C0 but \t \n (and the CR of a CRLF line end: lint --diff of a CRLF file), DEL, C1
_RAW_CONTROL = re.compile(rb"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]|\r(?!\n)|\xc2[\x80-\x9f]")


def output_bound(input_bytes: int) -> int:
    """Bound on diagnostics (stderr)."""
    return FIXED_OUTPUT_BYTES + OUTPUT_BYTES_PER_INPUT_BYTE * input_bytes


def data_bound(input_bytes: int) -> int:
    """Bound on everything a run writes, compiled outputs included."""
    return FIXED_OUTPUT_BYTES + DATA_BYTES_PER_INPUT_BYTE * input_bytes


@dataclass
class Run:
    """One run of matc: status, what it printed, and any exception that escaped."""
    argv: list
    status: object = None
    out: bytes = b""
    err: bytes = b""
    out_written: int = 0
    err_written: int = 0
    escaped: str | None = None           # "TypeError: ..." when something other than SystemExit left main

    @property
    def text(self) -> str:
        return (self.out + self.err).decode("utf-8", "replace")


def _run_of(argv, r) -> Run:
    """A :class:`Run` of ``argv`` from what cli_support's helpers return."""
    out, err = r.stdout or b"", r.stderr or b""
    return Run(cli_support.argv_of(argv), r.returncode, out, err, getattr(r, "out_written", len(out)),
               getattr(r, "err_written", len(err)), getattr(r, "escaped", None))


def run_inprocess(argv, stdin: bytes = b"") -> Run:
    """``matc.cli.main(argv)`` in this process (cli_support.matc), in the
    current directory, keeping CAPTURE_BYTES of each stream; an exception that
    escapes main is the run's ``escaped``, not raised."""
    r = cli_support.matc(*argv, input=stdin, cwd=os.getcwd(), check=False, keep=CAPTURE_BYTES)
    return _run_of(argv, r)


#: CPU seconds a guarded run may take before it counts as a hang (generous:
#: only a run that never ends should reach it).  CPU time, not wall time: on
#: the shared 2-core machine a run may get an eighth of a core, and the
#: 80,000-deep cases took 10 s of CPU in 106 s.
HANG_SECONDS = 60
#: A run blocked without using the CPU (waiting on a FIFO) is stopped after
#: this many times its CPU seconds of wall time.
HANG_WALL_FACTOR = 10
#: Seconds past that after which a hang that no signal interrupts (a lock in
#: a C library) ends the whole test process with every thread's stack
#: (faulthandler): pytest-xdist reports the test as crashed and goes on.
HANG_BACKSTOP_SECONDS = 60


class Hang(BaseException):
    """A guarded run past its time.  Not an Exception: matc's own handler of
    unexpected exceptions must not turn it into an "internal error" line."""


def run_guarded(argv, stdin: bytes = b"", *, cwd=None, timeout: float = HANG_SECONDS,
                memory: int | None = 4 << 30) -> Run:
    """:func:`run_inprocess` in ``cwd``, as a hostile case needs it: a run
    past ``timeout`` seconds of CPU is stopped (its status "hang") and a runaway
    allocation past ``memory`` more bytes of address space is a MemoryError (the
    run's ``escaped``), so either fails one test, not the session.

    In this process, not a forked child: a child forked from pytest inherits
    the state of threads it does not have (OpenEXR's pool, GL's, Dask's): a
    child that writes an EXR after the parent wrote one waits for ever for
    the pool, and forked runs hung so in the suite (7 cases x 20 s each, then
    passing when retried in a fresh interpreter)."""
    cwd = os.fspath(cwd) if cwd is not None else os.getcwd()
    with _address_space(memory), _time_limit(timeout):
        try:
            r = cli_support.matc(*argv, input=stdin, cwd=cwd, check=False, keep=CAPTURE_BYTES)
        except Hang:
            return Run(cli_support.argv_of(argv), status="hang",
                       escaped=f"hang: no result in {timeout} s of CPU or {timeout * HANG_WALL_FACTOR} s")
    return _run_of(argv, r)


@contextlib.contextmanager
def _time_limit(seconds: float):
    """Hang raised in the main thread after ``seconds`` of this process's CPU
    time (SIGPROF) or HANG_WALL_FACTOR times that of wall time (SIGALRM): a
    signal interrupts a blocked read or a thread's join.  faulthandler's exit
    with every stack HANG_BACKSTOP_SECONDS later.  No limit where there are no
    interval timers, or off the main thread."""
    import faulthandler
    import signal
    import threading
    if not hasattr(signal, "setitimer") or threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum, frame):
        raise Hang()
    wall = seconds * HANG_WALL_FACTOR
    timers = ((signal.SIGPROF, signal.ITIMER_PROF, seconds), (signal.SIGALRM, signal.ITIMER_REAL, wall))
    previous = [signal.signal(sig, stop) for sig, _, _ in timers]
    for _, timer, after in timers:
        signal.setitimer(timer, after)
    faulthandler.dump_traceback_later(wall + HANG_BACKSTOP_SECONDS, exit=True, file=sys.__stderr__)
    try:
        yield
    finally:
        for (sig, timer, _), handler in zip(timers, previous):
            signal.setitimer(timer, 0)
            signal.signal(sig, handler)
        faulthandler.cancel_dump_traceback_later()


@contextlib.contextmanager
def _address_space(extra: int | None):
    """This process's soft RLIMIT_AS at what it maps now plus ``extra`` bytes,
    put back after (Linux: /proc/self/status; elsewhere no limit)."""
    try:
        import resource
        mapped = next(int(line.split()[1]) * 1024 for line in Path("/proc/self/status").open()
                      if line.startswith("VmSize:"))
        soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    except (ImportError, OSError, StopIteration, ValueError):
        extra = None
    if extra is None:
        yield
        return
    limit = min(v for v in (mapped + extra, soft, hard) if v != resource.RLIM_INFINITY)
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def run_subprocess(argv, *, cwd=None, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, timeout=60,
                   preexec=None, memory_bytes: int | None = 2 << 30, env=None) -> Run:
    """``python -m matc ARGV`` in a child (cli_support.process: real file
    descriptors), with an address-space limit so that a read of an endless
    device fails fast."""
    p = cli_support.process(*argv, cwd=cwd or os.getcwd(), stdin=stdin, stdout=stdout, timeout=timeout,
                            preexec=preexec, memory=memory_bytes, env=env, check=False)
    return _run_of(argv, p)


# --------------------------------------------------------------------------- the promises


def problems(run: Run, input_bytes: int = 0, extra_output: int = 0, check_stdout_controls: bool = True,
             diagnostics_on_stdout: bool = False, allowance_bytes: int = 0) -> list:
    """Every promise ``run`` broke, as short labels with a detail:
    ``escaped``, ``status``, ``internal``, ``traceback``, ``memory``,
    ``unbounded`` (too much output, or a diagnostic line past MAX_LINE_BYTES),
    ``control``.  ``allowance_bytes``: output the input asks for beyond its
    size (built-ins fitted to a tight error).  Empty when the run kept them all."""
    found = []
    if run.escaped:
        kind = run.escaped.split(":", 1)[0] if run.escaped.startswith(("hang", "crash")) else \
            "memory" if run.escaped.startswith("MemoryError") else "escaped"
        found.append((kind, run.escaped))
    elif run.status not in STATUSES:
        found.append(("status", f"exit status {run.status!r}"))
    text = run.text
    if "MemoryError" in text:
        found.append(("memory", _excerpt(text, "MemoryError")))
    elif "internal error" in text:
        found.append(("internal", _excerpt(text, "internal error")))
    if "Traceback (most recent call last)" in text:
        found.append(("traceback", _excerpt(text, "Traceback")))
    total = run.out_written + run.err_written + extra_output
    if total > data_bound(input_bytes) + allowance_bytes:
        found.append(("unbounded", f"{total} bytes of output for {input_bytes} bytes of input"))
    elif run.err_written + (run.out_written if diagnostics_on_stdout else 0) > output_bound(input_bytes):
        found.append(("unbounded", f"{total} bytes of diagnostics for {input_bytes} bytes of input"))
    for name, data in [("stderr", run.err)] + ([("stdout", run.out)] if diagnostics_on_stdout else []):
        longest = max((len(line) for line in data.split(b"\n")), default=0)
        if longest > MAX_LINE_BYTES:
            found.append(("unbounded", f"a {longest}-byte line on {name}"))
    streams = [("stderr", run.err)] + ([("stdout", run.out)] if check_stdout_controls else [])
    for name, data in streams:
        m = _RAW_CONTROL.search(_SGR.sub(b"", data))
        if m:
            found.append(("control", f"raw {m.group()!r} on {name}: "
                                     f"{data[max(0, m.start() - 40):m.start() + 20]!r}"))
    return found


def environment_lines(limit: int = 64) -> list:
    """Entries of this process's environment as the kernel shows them
    (/proc/self/environ), long enough to be unmistakable in an output."""
    try:
        raw = Path("/proc/self/environ").read_bytes()
    except OSError:
        return []
    entries = [e.decode("utf-8", "replace") for e in raw.split(b"\0")]
    return [e for e in entries if len(e) >= 16 and "=" in e][:limit]


def leaks(run: Run, secrets) -> str | None:
    """The first of ``secrets`` that ``run`` printed, cut to its name."""
    text = run.text
    for s in secrets:
        if s in text:
            return s.split("=", 1)[0]
    return None


def _excerpt(text: str, key: str) -> str:
    i = text.find(key)
    return text[i:i + 300].split("\n")[0]


def mentions(run: Run, *names: str) -> bool:
    """Whether the output mentions one of ``names`` (as given, or escaped as matc shows them)."""
    from matc.display import display_path
    text = run.text
    return any(n in text or display_path(n) in text for n in names)


#: A location in a diagnostic: file:line:col, "line N", "byte N" or "at /path".
LOCATION = re.compile(r":\d+:\d+:|\bline \d+|\bbyte \d+|\bat /")
#: One located error line of the text format, its parts named.
LOCATED = re.compile(r"^(?P<file>[^\n:]+):(?P<line>\d+):(?P<col>\d+): error: (?P<msg>[^\n]*)\[(?P<code>E\d+)\]$",
                     re.M)


def located(run: Run, code: str) -> list:
    """The located error lines of ``code`` that ``run`` printed (LOCATED matches)."""
    return [m for m in LOCATED.finditer(run.text) if m["code"] == code]


def assert_kept(run: Run, input_bytes: int = 0, *, text_stdout: bool = True, names=(), refuse: bool = False,
                leak_check: bool = True) -> None:
    """:func:`problems` found none (lint's text and github reports are its
    diagnostics, on stdout), nothing of the environment was printed, a
    ``refuse``d input was refused, and a refusal names one of ``names`` or a
    location; the failing run's command and stderr are in the message."""
    why = f"{run.argv}: status {run.status}\n{run.err[:1500].decode('utf-8', 'replace')}"
    lint_text = run.argv[:1] == ["lint"] and not ({"json", "sarif"} & set(run.argv))
    found = problems(run, input_bytes, check_stdout_controls=text_stdout, diagnostics_on_stdout=lint_text)
    assert not found, f"{found}\n{why}"
    if leak_check:
        leaked = leaks(run, environment_lines())
        assert leaked is None, f"the environment ({leaked}) is in the output\n{why}"
    if refuse:
        assert run.status in (1, 2), why
    if run.status != 0 and names:
        assert mentions(run, *names) or LOCATION.search(run.text), \
            f"the diagnostic names neither the file nor a location\n{why}"


# --------------------------------------------------------------------------- snapshots


def _fingerprint(p: Path, st: os.stat_result):
    kind = stat.S_IFMT(st.st_mode)
    if stat.S_ISDIR(st.st_mode):       # a folder's mtime moves with its entries, which are compared anyway
        return (kind, st.st_mode, st.st_ino)
    digest = None
    if stat.S_ISREG(st.st_mode) and st.st_size <= (4 << 20) and st.st_blocks:
        with contextlib.suppress(OSError):
            digest = hashlib.sha256(p.read_bytes()).hexdigest()
    return (kind, st.st_mode, st.st_size, st.st_mtime_ns, st.st_ino, digest,
            os.readlink(p) if stat.S_ISLNK(st.st_mode) else None)


def snapshot(root) -> dict:
    """Every entry under ``root`` (links not followed): kind, mode, size, mtime,
    inode, a hash of small regular files, a link's target.  The walk keeps
    its own stack: os.walk recurses, and a tree 1,100 folders deep is a case."""
    root_b = os.fsencode(Path(root))
    seen = {}
    todo = [root_b]
    while todo:
        d = todo.pop()
        with contextlib.suppress(OSError):
            for n in sorted(os.listdir(d)):
                full = os.path.join(d, n)
                with contextlib.suppress(OSError):
                    st = os.lstat(full)
                    seen[os.fsdecode(os.path.relpath(full, root_b))] = _fingerprint(Path(os.fsdecode(full)), st)
                    if stat.S_ISDIR(st.st_mode):
                        todo.append(full)
    return seen


def touched(before: dict, after: dict, allowed=()) -> list:
    """Entries created, removed or changed, except those in ``allowed``
    (relative paths; an allowed directory allows what is inside it)."""
    allowed = [a.rstrip("/") for a in allowed]

    def ok(name):
        return any(name == a or name.startswith(a + "/") for a in allowed)
    changed = []
    for name in sorted(set(before) | set(after)):
        if ok(name) or before.get(name) == after.get(name):
            continue
        what = "created" if name not in before else "removed" if name not in after else "changed"
        changed.append(f"{what} {name!r}")
    return changed


# --------------------------------------------------------------------------- hostile files


def make_fifo(path) -> Path | None:
    if not hasattr(os, "mkfifo"):
        return None
    os.mkfifo(path)
    return Path(path)


#: Scratch device nodes by what they do (Linux major/minor numbers).
DEVICES = {"null": (1, 3), "zero": (1, 5), "full": (1, 7)}


def make_device(path, kind: str) -> Path | None:
    """A character device node at ``path`` (a copy of /dev/null, zero or full
    in a scratch dir), or None where this process may not make one."""
    if not hasattr(os, "mknod") or not sys.platform.startswith("linux"):
        return None
    try:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(*DEVICES[kind]))
    except (PermissionError, OSError):
        return None
    return Path(path)


def make_sparse(path, size: int) -> Path:
    """A file of ``size`` bytes that takes no disk (a hole)."""
    with open(path, "wb") as f:
        f.truncate(size)
    return Path(path)


def non_utf8_name(directory, stem: bytes = b"bad\xff\xfe", suffix: str = ".mat") -> str | None:
    """A str path whose name is not UTF-8 (surrogate-escaped, as Python gives
    argv), or None where the file system refuses such names."""
    raw = os.path.join(os.fsencode(directory), stem + suffix.encode())
    try:
        with open(raw, "wb"):
            pass
    except OSError:
        return None
    return os.fsdecode(raw)


GOOD_MAT = ("material m {\n"
            "    c = rgb(0.5, 0.25, 1)\n"
            "    output color(front: c * light(), back: c)\n"
            "}\n")


#: Every command that reads materials, by name: (argv for the input P, the
#: outputs it may write, whether its stdout is text).
READING = {
    "compile-bytes": (["compile", "P", "--target", "bytes"], (), False),
    "compile-json": (["compile", "P", "--target", "json"], (), True),
    "compile-glsl": (["compile", "P", "--target", "glsl"], (), True),
    # glslang and spirv-val run in a directory of their own: nothing else is touched
    "compile-spirv": (["compile", "P", "--target", "spirv", "-o", "out.spv"], ("out.spv",), True),
    "lint-text": (["lint", "P"], (), True),
    "lint-json": (["lint", "P", "--format", "json"], (), True),
    "lint-sarif": (["lint", "P", "--format", "sarif"], (), True),
    "lint-github": (["lint", "P", "--format", "github"], (), True),
    "import": (["import", "P"], (), True),
    "fmt": (["fmt", "P"], ("P",), True),
    "fmt-check": (["fmt", "--check", "P"], (), True),
    "bake": (["bake", "P", "-o", "out.png", "--size", "2", "-q"], ("out.png",), True),
    "preview": (["preview", "P", "-o", "p.png", "--size", "4", "--samples", "1"], ("p.png",), True),
    "bench": (["bench", "P", "--sizes", "2", "--samples", "1", "--memory", "off", "--precision", "float32"],
              (), True),
}


def reading_argv(name: str, path: str):
    """READING[name] for the input ``path``: (argv, outputs, whether stdout is text)."""
    argv, outputs, text = READING[name]
    return [path if a == "P" else a for a in argv], [path if o == "P" else o for o in outputs], text


#: A VML material of a blender over a colour and a light; {blend} and {light}
#: are the two enum values.
BLEND_LIGHT_VML = '''<?xml version="1.0"?>
<vml version="1.0">
<node-material id="n1" name="m">
  <fragments>
    <fragment-output id="f0"><label>color</label><front>f1</front></fragment-output>
    <fragment-blender id="f1"><type>{blend}</type><data_a>f2</data_a><data_b>f3</data_b></fragment-blender>
    <fragment-color id="f2"><color>0.5 0.5 0.5</color></fragment-color>
    <fragment-light id="f3"><type>{light}</type><normal_falloff>0</normal_falloff></fragment-light>
  </fragments>
</node-material>
</vml>
'''


# --------------------------------------------------------------------------- memory

#: A child's environment for address-space measurements: bands in the process
#: (no band workers, whose reader threads reserve address space of their own)
#: and one malloc arena (each thread's arena reserves 64 MiB more otherwise),
#: so that its peak address space is its arrays and its libraries.
BOUNDED_ENV = {"MATC_BAKE_PROCESSES": "1", "MALLOC_ARENA_MAX": "1"}

_VM_PEAK = """
import sys
sys.argv = ["matc", *sys.argv[1:]]
from matc.cli import main
try:
    main()
finally:
    print(next(int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmPeak")) * 1024)
"""


def vm_peak(argv, *, cwd=None) -> int:
    """The peak address space, in bytes, of ``matc ARGV`` run in a fresh
    interpreter with BOUNDED_ENV (Linux: /proc/self/status).  A test runs a
    small case of the command for this, and the large one under RLIMIT_AS of
    this plus what it may add: the interpreter's, the libraries' and the
    thread pools' reservations differ between machines."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), **BOUNDED_ENV)
    env.pop("MATC_DEBUG", None)
    p = subprocess.run([sys.executable, "-c", _VM_PEAK, *argv], cwd=cwd, capture_output=True, text=True,
                       env=env, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    return int(p.stdout.strip().splitlines()[-1])
