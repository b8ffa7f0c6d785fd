"""Writes matc/frontend/lalr_table.json: the grammar's LALR table, analysed
once here instead of at every start (``python -m matc.frontend.parser_table``
after editing matc/data/grammar/matc.lark or upgrading Lark; a test fails while the
file is stale, and until then matc analyses the grammar at each start).

The table is Lark's own serialised form (``Lark.memo_serialize``, what its
``cache=`` option pickles and its standalone generator prints) kept as JSON
in the package: loading it runs no code, and nothing is read from a
directory another user can write.  Lark numbers its states in an order that
changes from run to run; they are renumbered here in the order a walk from
the start state meets them, so the file changes only with the grammar.
"""
from __future__ import annotations

import json
import sys

from matc.frontend.parser import TABLE_OPTIONS, TABLE_PATH, grammar_path


def _canonical(table: dict) -> dict:
    """Lark's serialised parse table with its tokens numbered by name and its
    states by a breadth-first walk from the start states (shifts and gotos in
    the order of their token's name)."""
    names = sorted(table["tokens"].values())
    token = {n: i for i, n in enumerate(names)}
    actions = {s: {table["tokens"][t]: a for t, a in acts.items()} for s, acts in table["states"].items()}
    order: dict[int, int] = {}
    todo = [table["start_states"][k] for k in sorted(table["start_states"])]
    while todo:
        s = todo.pop(0)
        if s in order:
            continue
        order[s] = len(order)
        todo += [arg for name, (kind, arg) in sorted(actions[s].items()) if kind == 0]
    for s in sorted(set(actions) - set(order)):      # none in an LALR table; kept should one appear
        order[s] = len(order)
    states = {order[s]: {token[name]: [kind, order[arg] if kind == 0 else arg]
                         for name, (kind, arg) in sorted(acts.items())}
              for s, acts in sorted(actions.items(), key=lambda sa: order[sa[0]])}
    return {"tokens": dict(enumerate(names)), "states": states,
            "start_states": {k: order[v] for k, v in sorted(table["start_states"].items())},
            "end_states": {k: order[v] for k, v in sorted(table["end_states"].items())}}


def table_json(text: str) -> str:
    """The text of lalr_table.json for the grammar ``text``."""
    import lark
    from lark import Lark
    from lark.grammar import Rule
    from lark.lark import _LOAD_ALLOWED_OPTIONS
    from lark.lexer import TerminalDef

    data, memo = Lark(text, **TABLE_OPTIONS).memo_serialize([TerminalDef, Rule])
    # What is given when loading (transformer, callbacks) is not part of the table.
    data["options"] = {k: v for k, v in data["options"].items() if k not in _LOAD_ALLOWED_OPTIONS}
    data["parser"]["parser"] = _canonical(data["parser"]["parser"])
    return json.dumps({"lark": lark.__version__, "grammar": text, "data": data, "memo": memo},
                      separators=(",", ":"), sort_keys=True, ensure_ascii=True) + "\n"


def main() -> int:
    TABLE_PATH.write_text(table_json(grammar_path().read_text(encoding="utf-8")), encoding="utf-8")
    print(f"wrote {TABLE_PATH}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
