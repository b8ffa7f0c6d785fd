"""Each open document's diagnostics in the protocol's JSON text, kept from
one published version to the next, so that after an edit only the findings
it changed are converted again (converting all ~280 of a 5,000-line file,
lsprotocol objects and then cattrs' unstructuring, was ~13 ms of the ~50 ms
an edit's diagnostics took past the debounce)."""
from __future__ import annotations

from typing import Callable, Optional


def _key(d, path: str, lines) -> Optional[tuple]:
    """What the diagnostic's JSON form is a function of: the diagnostic (its
    spans' line and column numbers) and the text of the lines its spans are
    on (columns are counted in UTF-16 units of them); None where a span is in
    another file, whose lines may change on disk meanwhile (not kept)."""
    spans = [n.span for n in d.notes if n.span is not None]
    if d.span is not None:
        spans.append(d.span)
    texts = []
    for s in spans:
        if s.file != path:
            return None
        texts += (lines.text_of(s.line), lines.text_of(s.end_line))
    return d, tuple(texts)


class Memo:
    """By path: what ``make`` made of each item of the last call, so that a
    call after an edit makes only what the edit changed (bounded by one
    call).  The lint process keeps each finding's JSON text by the finding,
    the server each finding by its text: a reply of 280 findings was dumped,
    read and decoded whole at each edit (~4 ms)."""

    def __init__(self):
        self._kept: dict[str, dict] = {}
        self._ahead: dict[str, dict] = {}       # path -> what ahead() made for the next call

    def of(self, path: str, items, make: Callable, key: Optional[Callable] = None) -> list:
        """``make(x)`` of each of ``items``, the last call's where ``key(x)``
        (``x`` itself by default) matches, or what ahead() made since; a key
        of None is neither looked up nor kept."""
        old, new, out = self._kept.get(path, {}), {}, []
        early = self._ahead.pop(path, None) or {}
        for x in items:
            k = x if key is None else key(x)
            got = None if k is None else old.get(k)
            if got is None and k is not None:
                got = early.get(k)
            if got is None:
                got = make(x)
            if k is not None:
                new[k] = got
            out.append(got)
        self._kept[path] = new
        return out

    def ahead(self, path: str, items, make: Callable, key: Optional[Callable] = None):
        """``make(x)`` of those of ``items`` the last call has not, made now
        for the next call (while the lint process's other shares still lint,
        say); only what that call uses is kept after it."""
        old, early = self._kept.get(path, {}), self._ahead.setdefault(path, {})
        for x in items:
            k = x if key is None else key(x)
            if k is not None and k not in old and k not in early:
                early[k] = make(x)

    def forget(self, path: str):
        self._kept.pop(path, None)
        self._ahead.pop(path, None)


class Published(Memo):
    """By path: each diagnostic's JSON form as last published, by _key."""

    def forms(self, path: str, diags, lines, convert: Callable) -> list:
        """The JSON forms of ``diags`` (``convert`` makes one) in the text of
        ``lines``; those of the last call for ``path`` are used again where
        the key matches, and only this call's are kept (bounded by one
        publication).  Two equal findings in one call are converted twice
        (rare): a lookup less for each of the others."""
        return self.of(path, diags, convert, key=lambda d: _key(d, path, lines))

    def forms_ahead(self, path: str, diags, lines, convert: Callable):
        """forms() of ``diags`` made now, for the next call of forms()."""
        self.ahead(path, diags, convert, key=lambda d: _key(d, path, lines))
