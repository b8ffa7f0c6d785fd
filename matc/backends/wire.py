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
``ValueError``) carrying one diagnostic per problem.  A material the pipeline
checked is not checked again; any other is put to the one checker
(matc.passes.writable_problems: the validator's verdict on what can be written
at all, and the cycle check), so that nothing wrong reaches the wire even from
a caller that skipped the pipeline.  A node id that is not a u32 other than
0xFFFFFFFF, or an owner outside u8 (E901: these come from the command line),
are this back-end's own checks.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Iterable, Optional

from matc.diagnostics import Diagnostic, MatcError, diag
from matc.ir.fragments import (BOOL, ENUM, MATRIX16, NAME, NODE, RAMP_POINTS, REAL, REF, Fragment, Material,
                               Program, links, wire_fields)
from matc.ir.formats import CMD_FRAGMENT_CREATE, CMD_NODE_CREATE, NO_LINK, NODE_TYPE_MATERIAL, REAL64_ORDERS, U32_ANY
from matc.ir.graph import successors, topological_order
from matc.ir.printer import describe
from matc.passes import writable_problems
from matc.passes.cycles import detect_cycles

MAX_COMMAND_BYTES = 1496      # 1500-byte packet less its u32 packet id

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


def ordered_fragments(material: Material) -> list[tuple[int, Fragment]]:
    """The fragments in emission order: each after everything it links to, ties
    in the material's order.  Raises EncodeError (the cycle check's E300) on a cycle."""
    order = topological_order(successors(material))
    if len(order) < len(material.fragments):
        raise EncodeError(detect_cycles(material))
    return [(g, material.fragments[g]) for g in order]


def wire_ids(material: Material) -> dict[int, int]:
    """Graph id -> wire fragment id (1, 2, ... in emission order)."""
    return {gid: i + 1 for i, (gid, _) in enumerate(ordered_fragments(material))}


def _describe(material: Material, gid: int) -> str:
    return describe(gid, material.fragments[gid], material.ids_written)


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
        ids = {r: r for r in links(frag)}
    parts = [_U8.pack(CMD_FRAGMENT_CREATE), _U32.pack(node_id), _U16.pack(frag_id), _U8.pack(int(frag.TYPE))]
    for wf in wire_fields(frag):
        parts.extend(_field_parts(wf, getattr(frag, wf.name), ids, real64_order))
    return b"".join(parts)


def material_commands(material: Material, node_id: int, *, create_node: bool = False,
                      owner: int = 0, real64_order: str = "reference") -> list[Command]:
    """The commands that create ``material`` as node ``node_id``, one per entry."""
    if real64_order not in REAL64_ORDERS:
        raise ValueError(f"unknown real64 order {real64_order!r}")
    problems = _check_ids(node_id, owner) + writable_problems(material)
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
        problems += writable_problems(m)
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
