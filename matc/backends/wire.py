"""The protocol-bytes back-end: Verse material commands, byte for byte as the
reference implementation (protocol release 6) speaks them.

See shared/spec/wire-format.md.  The stream is a sequence of commands with no
packet framing (packet ids and the XOR key belong to a live connection):

* ``node_create`` (cmd 10): node_id u32, type u8 (2 = material), owner u8;
* ``m_fragment_create`` (cmd 68): node_id u32, frag_id u16, type u8, fields.

Fragments go out dependencies first (a topological order whose ties follow the
material's own fragment order, so the output is deterministic and a graph that
is already in dependency order keeps its order).  Wire fragment ids are 1, 2,
... in emission order; 0xFFFF is "no link", which both readings of the
published text accept (see the spec's note on null links).

What cannot be sent is refused, never silently altered: the encoder raises
:class:`EncodeError` (a :class:`~matc.diagnostics.MatcError` and a
``ValueError``) carrying one diagnostic per problem:

* a cycle (E300) or a link to a fragment that does not exist (E206): there is
  no order to send it in / no id to write;
* a string over 15 UTF-8 bytes (E202): the reference receiver loses sync after
  16 and the sender truncates above that; a string with a NUL or that is not
  encodable (E200): the sender would cut it short;
* an enumeration value the protocol does not define (E201), a value of the
  wrong type or out of its wire range (E200);
* a ramp without points (E205: the sender drops it), with more than 46 points
  (E204: no packet holds it), with positions not strictly increasing (E203:
  the sender truncates the ramp there), with a NaN position or a first
  position p where p - 1 == p, +-inf included (E208: the sender sends it
  with 0 points; see passes.validate.ramp_position_problem);
* more than 0xFFFE fragments (E209), a node id that is not a u32 other than
  0xFFFFFFFF or an owner outside u8 (E901: these come from the command line).

Callers that have run the validator will not see most of these; the checks are
here so that nothing wrong reaches the wire even when a pass misbehaves.
"""
from __future__ import annotations

import heapq
import struct
from dataclasses import dataclass
from enum import IntEnum
from typing import Iterable, Optional

from matc.diagnostics import Diagnostic, MatcError, diag
from matc.ir.fragments import (BOOL, ENUM, MATRIX16, MAX_FRAGMENTS, NAME, NAME_MAX_BYTES, NODE,
                  RAMP_MAX_POINTS, RAMP_POINTS, REAL, REF, Fragment, Material, Program,
                  RampPoint, Span, refs, wire_fields)
from matc.passes.validate import ramp_position_problem
from matc.ir.printer import describe

CMD_NODE_CREATE = 10
CMD_FRAGMENT_CREATE = 68
NODE_TYPE_MATERIAL = 2
NO_LINK = 0xFFFF
U32_ANY = 0xFFFFFFFF          # "server chooses": never a usable node id here
MAX_COMMAND_BYTES = 1496      # 1500-byte packet less its u32 packet id

REAL64_ORDERS = ("reference", "big-endian")

_U8, _U16, _U32 = struct.Struct(">B"), struct.Struct(">H"), struct.Struct(">I")
_WORDS = struct.Struct(">II")
_BE_DOUBLE = struct.Struct(">d")
_LE_BITS = struct.Struct("<Q")
_LE_DOUBLE = struct.Struct("<d")


class EncodeError(MatcError, ValueError):
    """The material cannot be sent as it is; ``diagnostics`` says why and where."""


# --------------------------------------------------------------------------- scalars


def pack_real64(x: float, order: str = "reference") -> bytes:
    """One real64. "reference": the double's two 32-bit words, each big-endian,
    low word first (what every little-endian reference host sent); "big-endian":
    the plain IEEE big-endian double that the published text implies."""
    if order == "reference":
        bits = _LE_BITS.unpack(_LE_DOUBLE.pack(x))[0]
        return _WORDS.pack(bits & 0xFFFFFFFF, bits >> 32)
    if order == "big-endian":
        return _BE_DOUBLE.pack(x)
    raise ValueError(f"unknown real64 order {order!r}; expected one of {', '.join(REAL64_ORDERS)}")


def pack_string16(s: str) -> bytes:
    """A string16 the caller has checked: its UTF-8 bytes and one NUL."""
    return s.encode("utf-8") + b"\0"


# --------------------------------------------------------------------------- order


def _order(material: Material, strict: bool) -> tuple[list[int], list[int], set[int]]:
    """Kahn's algorithm with a priority on material order.

    Returns (order, cycle_members_or_dependents, dangling link targets).  When
    ``strict`` is false a blocked graph (a cycle) is ordered anyway by taking
    the earliest remaining fragment, so that every graph has a deterministic
    order (the JSON back-end writes invalid graphs too)."""
    ids = list(material.fragments)
    index = {gid: i for i, gid in enumerate(ids)}
    users: dict[int, list[int]] = {gid: [] for gid in ids}
    pending: dict[int, int] = {}
    dangling: set[int] = set()
    for gid, frag in material.fragments.items():
        deps = set()
        for r in refs(frag):
            if r in index:
                deps.add(r)
            else:
                dangling.add(r)
        pending[gid] = len(deps)
        for d in deps:
            users[d].append(gid)
    ready = [index[g] for g in ids if pending[g] == 0]
    heapq.heapify(ready)
    order: list[int] = []
    blocked: list[int] = []
    done: set[int] = set()
    while len(order) < len(ids):
        if not ready:
            rest = [g for g in ids if g not in done]
            if strict:
                return order, rest, dangling
            if not blocked:
                blocked = rest
            ready.append(index[rest[0]])
        gid = ids[heapq.heappop(ready)]
        if gid in done:
            continue
        done.add(gid)
        order.append(gid)
        for u in users[gid]:
            pending[u] -= 1
            if pending[u] == 0 and u not in done:
                heapq.heappush(ready, index[u])
    return order, blocked, dangling


def _frag_span(material: Material, gid: int) -> Optional[Span]:
    frag = material.fragments.get(gid)
    return (frag.span if frag is not None else None) or material.span


def _describe(material: Material, gid: int) -> str:
    return describe(gid, material.fragments[gid], material.ids_written)


def ordered_fragments(material: Material) -> list[tuple[int, Fragment]]:
    """The fragments in emission order: each after everything it links to, ties
    in the material's order.  Raises EncodeError on a cycle."""
    order, blocked, _ = _order(material, strict=True)
    if blocked:
        names = ", ".join(_describe(material, g) for g in blocked[:8])
        more = f" and {len(blocked) - 8} more" if len(blocked) > 8 else ""
        raise EncodeError([diag(
            "E300", f"material {material.name!r}: no fragment order exists: {names}{more} "
            "are on a cycle or depend on one", _frag_span(material, blocked[0]))])
    return [(g, material.fragments[g]) for g in order]


def wire_ids(material: Material) -> dict[int, int]:
    """Graph id -> wire fragment id (1, 2, ... in emission order)."""
    return {gid: i + 1 for i, (gid, _) in enumerate(ordered_fragments(material))}


def lenient_order(material: Material) -> list[int]:
    """Emission order for any graph: as :func:`ordered_fragments` where one
    exists; a cycle is broken at its earliest fragment.  For writers of
    formats that can hold invalid graphs (JSON)."""
    return _order(material, strict=False)[0]


# --------------------------------------------------------------------------- checks


def _field_problem(wf, v) -> Optional[tuple[str, str]]:
    """(code, why) when field value ``v`` cannot go on the wire, else None."""
    k = wf.kind
    if k == REAL:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return "E200", f"expected a number, got {v!r}"
        return None
    if k == ENUM:
        if isinstance(v, bool) or not isinstance(v, int):
            return "E200", f"expected one of the {wf.enum.__name__} values, got {v!r}"
        if isinstance(v, IntEnum) and not isinstance(v, wf.enum):
            return "E200", f"expected a {wf.enum.__name__} value, got {v!r}"
        if v not in {m.value for m in wf.enum}:
            return "E201", f"{v} is not a {wf.enum.__name__} value the protocol defines"
        return None
    if k == BOOL:
        if v not in (True, False) or not isinstance(v, (bool, int)):
            return "E200", f"expected a boolean, got {v!r}"
        return None
    if k == NODE:
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 0xFFFFFFFF:
            return "E200", f"expected a node id (u32), got {v!r}"
        return None
    if k == NAME:
        if not isinstance(v, str):
            return "E200", f"expected a string, got {v!r}"
        try:
            raw = v.encode("utf-8")
        except UnicodeEncodeError:
            return "E200", f"{v!r} cannot be encoded as UTF-8"
        if b"\0" in raw:
            return "E200", f"{v!r} holds a NUL character; the sender would cut it there"
        if len(raw) > NAME_MAX_BYTES:
            return "E202", (f"{v!r} is {len(raw)} bytes; the reference receiver keeps in step "
                            f"only up to {NAME_MAX_BYTES}")
        return None
    if k == MATRIX16:
        if not isinstance(v, (tuple, list)) or len(v) != 16 or any(
                isinstance(x, bool) or not isinstance(x, (int, float)) for x in v):
            return "E200", "expected 16 numbers"
        return None
    if k == RAMP_POINTS:
        if not isinstance(v, (tuple, list)) or any(not isinstance(p, RampPoint) for p in v):
            return "E200", "expected a sequence of ramp points"
        if not v:
            return "E205", "a ramp without points is not sent at all by the reference sender"
        if len(v) > RAMP_MAX_POINTS:
            return "E204", (f"{len(v)} points; at most {RAMP_MAX_POINTS} fit in one "
                            f"{MAX_COMMAND_BYTES}-byte command")
        for p in v:
            if any(isinstance(x, bool) or not isinstance(x, (int, float))
                   for x in (p.pos, p.red, p.green, p.blue)):
                return "E200", f"ramp point {p!r} holds a value that is not a number"
        return ramp_position_problem(v)
    if k == REF:
        if v is not None and (isinstance(v, bool) or not isinstance(v, int)):
            return "E200", f"expected a fragment id, got {v!r}"
        return None
    return "E200", f"unknown wire kind {k}"  # pragma: no cover - ir.py defines the kinds


def check_material(material: Material) -> list[Diagnostic]:
    """Every reason ``material`` cannot be encoded (empty: it can)."""
    out: list[Diagnostic] = []
    for gid, frag in material.fragments.items():
        if not isinstance(frag, Fragment) or frag.TYPE is None:
            return [diag("E200", f"material {material.name!r}: {gid} is not a fragment",
                         material.span)]
    if len(material.fragments) > MAX_FRAGMENTS:
        out.append(diag("E209", f"material {material.name!r} has {len(material.fragments)} "
                                f"fragments; wire ids number at most {MAX_FRAGMENTS}",
                        material.span))
    for gid, frag in material.fragments.items():
        for wf in wire_fields(frag):
            v = getattr(frag, wf.name)
            problem = _field_problem(wf, v)
            if problem is None and wf.kind == REF and v is not None and v not in material.fragments:
                problem = "E206", f"links to fragment {v}, which does not exist"
            if problem:
                code, why = problem
                out.append(diag(code, f"material {material.name!r}, {_describe(material, gid)} "
                                      f"{frag.TYPE.name.lower()}.{wf.name}: {why}",
                                frag.span or material.span))
    try:
        ordered_fragments(material)
    except EncodeError as e:
        out.extend(e.diagnostics)
    return out


def _check_ids(node_id: int, owner: int) -> list[Diagnostic]:
    out = []
    if isinstance(node_id, bool) or not isinstance(node_id, int) or not 0 <= node_id < U32_ANY:
        out.append(diag("E901", f"node id {node_id!r} is not a u32 below 0xFFFFFFFF "
                                "(0xFFFFFFFF would ask the server to choose one)"))
    if isinstance(owner, bool) or not isinstance(owner, int) or not 0 <= owner <= 0xFF:
        out.append(diag("E901", f"owner {owner!r} is not a u8"))
    return out


# --------------------------------------------------------------------------- commands


@dataclass(frozen=True)
class Command:
    """One command as its fields' bytes (for readable dumps) and what it says."""
    parts: tuple[bytes, ...]
    comment: str

    @property
    def data(self) -> bytes:
        return b"".join(self.parts)


def _real_repr(x: float) -> str:
    return repr(float(x))


def _field_parts(wf, v, ids: dict[int, int], order: str) -> list[bytes]:
    k = wf.kind
    if k == REAL:
        return [pack_real64(float(v), order)]
    if k == ENUM:
        return [_U8.pack(int(v))]
    if k == BOOL:
        return [_U8.pack(1 if v else 0)]
    if k == NODE:
        return [_U32.pack(v)]
    if k == NAME:
        return [pack_string16(v)]
    if k == REF:
        return [_U16.pack(NO_LINK if v is None else ids[v])]
    if k == MATRIX16:
        return [pack_real64(float(x), order) for x in v]
    if k == RAMP_POINTS:
        parts = [_U8.pack(len(v))]
        for p in v:
            parts.extend(pack_real64(float(x), order) for x in (p.pos, p.red, p.green, p.blue))
        return parts
    raise AssertionError(k)  # pragma: no cover


def _field_text(wf, v, ids: dict[int, int]) -> str:
    k = wf.kind
    if k == REAL:
        return _real_repr(v)
    if k == ENUM:
        return wf.enum(v).name.lower()
    if k == BOOL:
        return "true" if v else "false"
    if k == NODE:
        return "none" if v == U32_ANY else str(v)
    if k == NAME:
        return repr(v)
    if k == REF:
        return "none" if v is None else f"#{ids[v]}"
    if k == MATRIX16:
        return "[" + " ".join(_real_repr(x) for x in v) + "]"
    if k == RAMP_POINTS:
        return "[" + ", ".join(f"({' '.join(_real_repr(x) for x in (p.pos, p.red, p.green, p.blue))})"
                               for p in v) + "]"
    raise AssertionError(k)  # pragma: no cover


def fragment_create(node_id: int, frag_id: int, frag: Fragment, ids: Optional[dict] = None, *,
                    real64_order: str = "reference") -> bytes:
    """One m_fragment_create command with an explicit fragment id (0 included, as a
    server hands out).  ``ids`` maps the fragment's links to wire ids (default:
    links are already wire ids)."""
    if ids is None:
        ids = {r: r for r in refs(frag)}
    parts = [_U8.pack(CMD_FRAGMENT_CREATE), _U32.pack(node_id), _U16.pack(frag_id), _U8.pack(int(frag.TYPE))]
    for wf in wire_fields(frag):
        parts.extend(_field_parts(wf, getattr(frag, wf.name), ids, real64_order))
    return b"".join(parts)


def material_commands(material: Material, node_id: int, *, create_node: bool = False,
                      owner: int = 0, real64_order: str = "reference") -> list[Command]:
    """The commands that create ``material`` as node ``node_id``, one per entry."""
    if real64_order not in REAL64_ORDERS:
        raise ValueError(f"unknown real64 order {real64_order!r}")
    problems = _check_ids(node_id, owner) + check_material(material)
    if problems:
        raise EncodeError(problems)
    order = ordered_fragments(material)
    ids = {gid: i + 1 for i, (gid, _) in enumerate(order)}
    node = _U32.pack(node_id)
    cmds: list[Command] = []
    if create_node:
        cmds.append(Command((_U8.pack(CMD_NODE_CREATE), node, _U8.pack(NODE_TYPE_MATERIAL),
                             _U8.pack(owner)),
                            f"node_create node {node_id} material owner {owner}"))
    for gid, frag in order:
        parts = [_U8.pack(CMD_FRAGMENT_CREATE), node, _U16.pack(ids[gid]), _U8.pack(int(frag.TYPE))]
        texts = []
        for wf in wire_fields(frag):
            v = getattr(frag, wf.name)
            parts.extend(_field_parts(wf, v, ids, real64_order))
            texts.append(f"{wf.name}={_field_text(wf, v, ids)}")
        cmd = Command(tuple(parts), f"#{ids[gid]} {frag.TYPE.name.lower()} {' '.join(texts)}".rstrip())
        if len(cmd.data) > MAX_COMMAND_BYTES:  # pragma: no cover - the ramp check keeps to this
            raise EncodeError([diag("E204", f"material {material.name!r}, {_describe(material, gid)}: "
                                            f"{len(cmd.data)}-byte command exceeds {MAX_COMMAND_BYTES}",
                                    frag.span or material.span)])
        cmds.append(cmd)
    return cmds


def encode_material(material: Material, node_id: int, *, create_node: bool = False,
                    owner: int = 0, real64_order: str = "reference") -> bytes:
    """The byte stream that creates ``material`` as material node ``node_id``."""
    return b"".join(c.data for c in material_commands(
        material, node_id, create_node=create_node, owner=owner, real64_order=real64_order))


def program_commands(program: Program, first_node_id: int, *, create_node: bool = False,
                     owner: int = 0, real64_order: str = "reference") -> list[list[Command]]:
    """Per material (node ids ``first_node_id``, ``first_node_id + 1``, ...), its
    commands.  Every material is checked before any is encoded, so the
    EncodeError lists all problems of the program at once."""
    problems: list[Diagnostic] = []
    n = len(program.materials)
    last = first_node_id + max(n - 1, 0) if isinstance(first_node_id, int) else first_node_id
    problems += _check_ids(first_node_id, owner)
    if not problems and n and not last < U32_ANY:
        problems.append(diag("E901", f"{n} materials from node id {first_node_id} run past "
                                     "the largest node id 0xFFFFFFFE"))
    for m in program.materials:
        problems += check_material(m)
    if problems:
        raise EncodeError(problems)
    return [material_commands(m, first_node_id + i, create_node=create_node, owner=owner,
                              real64_order=real64_order)
            for i, m in enumerate(program.materials)]


def encode_program(program: Program, first_node_id: int, *, create_node: bool = False,
                   owner: int = 0, real64_order: str = "reference") -> bytes:
    """All materials of ``program``, as consecutive material nodes."""
    return b"".join(c.data for cmds in program_commands(
        program, first_node_id, create_node=create_node, owner=owner, real64_order=real64_order)
        for c in cmds)


def format_commands(commands: Iterable[Command]) -> str:
    """A readable hex dump: one command per line, fields apart, a comment after."""
    lines = []
    for c in commands:
        lines.append(" ".join(p.hex() for p in c.parts) + "  # " + c.comment)
    return "\n".join(lines) + "\n"
