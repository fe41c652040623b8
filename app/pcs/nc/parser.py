"""Lexical layer of SINUMERIK part programs: blocks, address words, statements, marks, caps.

One left-to-right pass per block, so a parse is O(program length): every regular expression
here is unambiguous (no two quantifiers can share a character, so there is no backtracking
beyond a run of letters, digits or blanks), each character is consumed by at most one
token, and a skipped value, argument list or string is jumped over, never re-scanned. The
caps (:class:`NcLimits`) bound what one request may cost on top of that.
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass, replace
from typing import NamedTuple

# -- caps ---------------------------------------------------------------------------------------
# Real 840D drilling programs: one hole is 3-5 blocks (approach, marked hole block, cycle,
# retract), so a panel with thousands of holes is tens of thousands of lines and one or two
# MB; CAM contour programs reach a few hundred thousand short lines. The caps sit above both
# and below what one request may cost the service: parse and rewrite are linear, but every
# marked line is one compensation (the dominant cost), hence the lower cap on marks. A block
# on the 840D is at most 512 characters, i.e. at most 256 words of two characters.
MAX_PROGRAM_BYTES = 8 * 1024 * 1024
MAX_LINES = 200_000
MAX_WORDS_PER_LINE = 256
MAX_MARKED_LINES = 10_000
MAX_POINT_ID = 2**24 - 1
"""H values reach the PLC as 32-bit REALs: integers are exact up to 2**24."""
_MAX_BLOCK_DIGITS = 10  # N0..N9999999999: longer digit runs are not block numbers


@dataclass(frozen=True)
class NcLimits:
    """Caps of one parse (None: no cap; for tests and trusted local use only)."""

    max_bytes: int | None = MAX_PROGRAM_BYTES
    max_lines: int | None = MAX_LINES
    max_words_per_line: int | None = MAX_WORDS_PER_LINE
    max_marked_lines: int | None = MAX_MARKED_LINES


DEFAULT_LIMITS = NcLimits()
NO_LIMITS = NcLimits(None, None, None, None)


class NcLimitError(ValueError):
    """A program over one of the caps. ``field``: ``bytes``, ``lines``, ``words_per_line`` or
    ``marked_lines``; ``status``: the HTTP status it stands for (413 too large, 422 a block
    no 840D accepts); ``line_no`` where it was found (1-based), if it is one line's fault."""

    def __init__(
        self, field: str, limit: int, detail: str, *, status: int, line_no: int | None = None
    ) -> None:
        super().__init__(detail)
        self.field = field
        self.limit = limit
        self.detail = detail
        self.status = status
        self.line_no = line_no

    @property
    def code(self) -> str:
        """The stable problem code: ``program_too_large`` (413) or ``block_too_long``."""
        return "program_too_large" if self.status == 413 else "block_too_long"


class NcBudgetError(TimeoutError):
    """The work passed its deadline (``time.monotonic()`` seconds); ``where`` says how far it
    got, e.g. ``"parse, line 81920 of 200000"``."""

    def __init__(self, where: str) -> None:
        super().__init__(f"time budget exceeded ({where})")
        self.where = where


_CHECK_EVERY = 256  # lines between two deadline checks (a clock read costs ~50 ns)


def check_deadline(deadline: float | None, where: str) -> None:
    """Raise :class:`NcBudgetError` when ``deadline`` (monotonic seconds) has passed."""
    if deadline is not None and time.monotonic() > deadline:
        raise NcBudgetError(where)


# -- tokens -------------------------------------------------------------------------------------
_LINE = re.compile(r"[^\r\n]*(\r\n|\n|\r|$)")
# "1.", "1.5", ".5": the fractional part is optional, so "\d+" and "\d*" never compete.
_NUMBER = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)"
_NUMBER_RE = re.compile(_NUMBER)
_ACIC_RE = re.compile(rf"(AC|IC)[ \t]*\([ \t]*({_NUMBER})[ \t]*\)", re.IGNORECASE)
# A word: an address with optional extension, "=" and a value (A2=30, RPL=45, X = 5), or a
# single letter directly followed by a number (X10.5, compact blocks G1X10Y20: digits may
# precede the letter). An identifier otherwise (TRAORI, DRILL_CYC, $P_UIFR, labels).
# The common case, a plain number ending at a blank (or the code's end), is read by the
# token itself; any other value is delimited by _value_end.
_TOKEN = re.compile(
    r"(?<![A-Za-z_$.'\]\)])"
    rf"(?:(?P<ea>[A-Za-z]+[0-9]*)[ \t]*=(?!=)[ \t]*(?:(?P<en>{_NUMBER})(?![^ \t]))?"
    rf"|(?P<ca>[A-Za-z])(?P<cn>{_NUMBER}))"
    r"|(?<![A-Za-z0-9_$])(?P<id>[$A-Za-z_][A-Za-z0-9_]*)"
)
_VALUE_RUN = re.compile(r"[^ \t()\[\]\"]+")
_BLANKS = re.compile(r"[ \t]*")
_BLOCKNO = re.compile(r"[ \t]*(?:/[0-9]?[ \t]*)?(?:N|:)[ \t]*([0-9]+)", re.IGNORECASE)
_STRING = re.compile(r'"[^"]*"?')


class Word(NamedTuple):
    """One address word; spans are offsets into the line's text (without line ending). (A
    named tuple: a large program has millions of words, and a tuple is the cheapest
    immutable record to build.)"""

    address: str
    """Upper case address including its extension: ``X``, ``A2``, ``H10``, ``G``, ``N``."""
    start: int
    end: int
    value_start: int
    value_text: str
    has_eq: bool
    value: float | None
    """Numeric value for plain numbers and AC(n)/IC(n) (``inf`` when the digits overflow a
    float); None for expressions."""
    kind: str
    """``plain``, ``AC``, ``IC`` or ``expr``."""


class Statement(NamedTuple):
    """An identifier outside any word: ``kind`` ``bare`` (``TRAORI``, ``GOTOF``), ``call``
    (followed by an argument list: ``CYCLE81(...)``), ``assign`` (``$P_UIFR[1]=...``,
    ``PCS_SEQ=...``), ``label`` (``WAIT_RES:``) or ``operand`` (``$AA_IM[X]`` in a
    condition)."""

    name: str
    kind: str
    start: int


@dataclass(frozen=True)
class Mark:
    """Why a line is marked and its point id (None: the marker's value is not an integer in
    0..MAX_POINT_ID)."""

    source: str  # "hfunction" or "comment"
    point_id: int | None
    detail: str = ""


@dataclass(frozen=True)
class Line:
    """One block. ``text`` excludes the line ending ``eol``; ``offset`` is where it starts in
    the program text."""

    line_no: int
    offset: int
    text: str
    eol: str
    code_end: int
    words: tuple[Word, ...]
    keywords: frozenset[str]
    """Upper-case identifiers of the block outside words (statements and assigned names)."""
    block_number: int | None
    mark: Mark | None
    statements: tuple[Statement, ...] = ()

    @property
    def comment(self) -> str | None:
        return self.text[self.code_end + 1 :] if self.code_end < len(self.text) else None

    @property
    def g_codes(self) -> tuple[int, ...]:
        """Integer G codes of the block (``G1``, ``G=1``); other G words are not G codes the
        parser can name (see :attr:`odd_g_words`)."""
        return tuple(g for g in (_g_code(w) for w in self.words if w.address == "G") if g >= 0)

    @property
    def odd_g_words(self) -> tuple[Word, ...]:
        """G words that are not a small non-negative integer (``G=R1``, ``G1.5``, 400 digits)."""
        return tuple(w for w in self.words if w.address == "G" and _g_code(w) < 0)

    @property
    def h_functions(self) -> tuple[tuple[int, str], ...]:
        """(extension, value text) of every H word (at most 3 per block on the 840D)."""
        return tuple((_h_extension(w.address), w.value_text) for w in self.words if _is_h(w))

    @property
    def label(self) -> str | None:
        return next((s.name for s in self.statements if s.kind == "label"), None)


def _g_code(w: Word) -> int:
    v = w.value
    if w.kind != "plain" or v is None or not (0 <= v < 10_000) or v != int(v):
        return -1
    return int(v)


@dataclass(frozen=True)
class Marker:
    """What marks a line: an H function (``"H10"`` = extension 10, ``"H"`` = no extension) and/or
    a comment tag at the start of the comment (``"PCS"``: ``; PCS``, ``; PCS 17``, ``; PCS id=17``).
    """

    hfunction: str | None = "H10"
    comment_tag: str | None = "PCS"

    def __post_init__(self) -> None:
        if self.hfunction is not None and not re.fullmatch(r"H[0-9]{0,3}", self.hfunction.upper()):
            raise ValueError(f"marker H function must look like H or H10, got {self.hfunction!r}")
        if self.comment_tag is not None and not re.fullmatch(r"[A-Za-z_]\w*", self.comment_tag):
            raise ValueError(f"comment tag must be a word, got {self.comment_tag!r}")


DEFAULT_MARKER = Marker()


@dataclass(frozen=True)
class Program:
    """A parsed part program: ``"".join(l.text + l.eol for l in lines) == text``."""

    text: str
    lines: tuple[Line, ...]
    marker: Marker

    @property
    def marked(self) -> tuple[Line, ...]:
        return tuple(ln for ln in self.lines if ln.mark is not None)

    def line(self, line_no: int) -> Line:
        return self.lines[line_no - 1]


def _is_h(w: Word) -> bool:
    return w.address[0] == "H" and (len(w.address) == 1 or w.address[1:].isdigit())


def _h_extension(address: str) -> int:
    return int(address[1:]) if len(address) > 1 else 0


def _parse_value(text: str) -> tuple[float | None, str]:
    t = text.strip(" \t")
    if _NUMBER_RE.fullmatch(t):
        return float(t), "plain"  # float() of a long digit string is inf, never an error
    m = _ACIC_RE.fullmatch(t)
    if m:
        return float(m.group(2)), m.group(1).upper()
    return None, "expr"


def mask_strings(code: str) -> str:
    """The inside of every "..." replaced by blanks (same length, quotes kept) so no word or
    statement is found in a string."""
    if '"' not in code:
        return code

    def blank(m: re.Match[str]) -> str:
        s = m.group(0)
        closed = len(s) > 1 and s.endswith('"')
        return '"' + " " * (len(s) - 2) + '"' if closed else '"' + " " * (len(s) - 1)

    return _STRING.sub(blank, code)


def comment_start(text: str) -> int:
    """Index of the first ';' outside a string, or len(text)."""
    semi = text.find(";")
    if semi < 0:
        return len(text)
    pos = 0
    while True:
        q = text.find('"', pos, semi)
        if q < 0:
            return semi
        close = text.find('"', q + 1)
        if close < 0:
            return len(text)  # an open string runs to the end of the line
        pos = close + 1
        if pos > semi:
            semi = text.find(";", pos)
            if semi < 0:
                return len(text)


def _value_end(masked: str, i: int) -> int:
    """End of a value starting at ``i``: up to a blank at parenthesis depth 0 (strings, runs
    of other characters and brackets are stepped over, so this is linear)."""
    depth = 0
    n = len(masked)
    j = i
    while j < n:
        ch = masked[j]
        if ch in "([":
            depth += 1
        elif ch in ")]":
            depth -= 1
        elif ch == '"':
            close = masked.find('"', j + 1)
            j = n if close < 0 else close + 1
            continue
        elif ch in " \t":
            if depth <= 0:
                break
        else:
            run = _VALUE_RUN.match(masked, j)
            assert run is not None  # masked[j] is none of the run's stop characters
            j = run.end()
            continue
        j += 1
    return j


def _group_end(masked: str, i: int) -> int:
    """Index after the bracket or parenthesis group opening at ``i`` (or the end of code)."""
    opening = masked[i]
    closing = ")" if opening == "(" else "]"
    depth = 0
    n = len(masked)
    j = i
    while j < n:
        ch = masked[j]
        if ch == opening:
            depth += 1
        elif ch == closing:
            depth -= 1
            if depth == 0:
                return j + 1
        elif ch == '"':
            close = masked.find('"', j + 1)
            j = n if close < 0 else close + 1
            continue
        j += 1
    return n


def _skip_blanks(masked: str, i: int) -> int:
    m = _BLANKS.match(masked, i)
    assert m is not None  # the pattern matches the empty string
    return m.end()


def tokenize(
    code: str, *, max_words: int | None = None, line_no: int = 0
) -> tuple[list[Word], list[Statement]]:
    """Words and statements of one block's code (the text before its comment)."""
    masked = mask_strings(code)
    n = len(masked)
    words: list[Word] = []
    stmts: list[Statement] = []
    pos = 0
    first = True  # nothing but a block number so far: a label may come
    while pos < n:
        m = _TOKEN.search(masked, pos)
        if m is None:
            break
        if max_words is not None and len(words) + len(stmts) >= max_words:
            raise NcLimitError(
                "words_per_line",
                max_words,
                f"line {line_no}: more than {max_words} words in one block "
                "(an 840D block has at most 512 characters)",
                status=422,
                line_no=line_no,
            )
        ea, en, ca, cn, ident = m.groups()
        if ident is None:
            if en is not None or cn is not None:  # a plain number
                vs, ve = m.span("en" if en is not None else "cn")
                vt = code[vs:ve]
                address = (ea or ca).upper()
                w = Word(address, m.start(), ve, vs, vt, ea is not None, float(vt), "plain")
            else:
                vs = m.end()
                ve = _value_end(masked, vs)
                if ve <= vs:
                    pos = vs
                    continue
                vt = code[vs:ve]
                value, kind = _parse_value(vt)
                address = ea.upper()
                w = Word(address, m.start(), ve, vs, vt, True, value, kind)
            words.append(w)
            if address != "N":
                first = False
            pos = ve
            continue
        name = ident.upper()
        j = _skip_blanks(masked, m.end())
        nxt = masked[j] if j < n else ""
        if nxt == "[":
            j = _skip_blanks(masked, _group_end(masked, j))
            nxt = masked[j] if j < n else ""
            if nxt == "=" and masked[j + 1 : j + 2] != "=":
                stmts.append(Statement(name, "assign", m.start()))
                pos = _value_end(masked, _skip_blanks(masked, j + 1))
            else:
                stmts.append(Statement(name, "operand", m.start()))
                pos = j
        elif nxt == "=" and masked[j + 1 : j + 2] != "=":
            stmts.append(Statement(name, "assign", m.start()))
            pos = _value_end(masked, _skip_blanks(masked, j + 1))
        elif nxt == "(":
            stmts.append(Statement(name, "call", m.start()))
            pos = _group_end(masked, j)
        elif nxt == ":" and first and not name.startswith("$"):
            stmts.append(Statement(name, "label", m.start()))
            pos = j + 1
        else:
            stmts.append(Statement(name, "bare", m.start()))
            pos = m.end()
        first = False
    return words, stmts


_COMMENT_TAG_CACHE: dict[str, re.Pattern[str]] = {}


def _point_id(digits: str) -> int | None:
    """A point id from its digits; None when it is above :data:`MAX_POINT_ID` (and without
    converting thousands of digits: Python refuses int() of more than 4300)."""
    d = digits.lstrip("0") or "0"
    if len(d) > 8:
        return None
    v = int(d)
    return v if v <= MAX_POINT_ID else None


def _comment_mark(comment: str, tag: str) -> Mark | None:
    pat = _COMMENT_TAG_CACHE.get(tag)
    if pat is None:
        # the id: a digit run (the "\b" after it keeps "17a" from being read as 17)
        pat = re.compile(
            rf"[ \t]*{re.escape(tag)}\b(?:[ \t]*(?:id[ \t]*)?[=:]?[ \t]*(?P<id>[0-9]+)\b)?",
            re.IGNORECASE,
        )
        _COMMENT_TAG_CACHE[tag] = pat
    m = pat.match(comment)
    if not m:
        return None
    if m.group("id") is None:
        return Mark("comment", None, "comment tag")
    pid = _point_id(m.group("id"))
    detail = "comment tag" if pid is not None else f"comment id above {MAX_POINT_ID}"
    return Mark("comment", pid, detail)


def _h_mark(w: Word) -> Mark:
    v = w.value
    pid = None
    if w.kind == "plain" and v is not None and math.isfinite(v) and 0 <= v <= MAX_POINT_ID:
        pid = int(v) if v == int(v) else None
    text = w.value_text if len(w.value_text) <= 40 else w.value_text[:37] + "..."
    return Mark("hfunction", pid, f"{w.address}={text}")


def _utf8_size(text: str) -> int:
    if text.isascii():
        return len(text)
    return len(text.encode("utf-8", "surrogatepass"))


def parse_program(  # noqa: C901
    text: str,
    marker: Marker = DEFAULT_MARKER,
    *,
    limits: NcLimits = DEFAULT_LIMITS,
    deadline: float | None = None,
) -> Program:
    """Split ``text`` into blocks (LF, CRLF and CR endings kept as they are) and read words,
    statements, block numbers and marks. Lossless: the lines' text and endings rebuild
    ``text``. O(len(text)).

    Raises :class:`NcLimitError` over a cap of ``limits`` and :class:`NcBudgetError`
    after ``deadline`` (``time.monotonic()`` seconds)."""
    if limits.max_bytes is not None and len(text) > limits.max_bytes // 4:
        size = _utf8_size(text)
        if size > limits.max_bytes:
            raise NcLimitError(
                "bytes",
                limits.max_bytes,
                f"program has {size} bytes (UTF-8), at most {limits.max_bytes}",
                status=413,
            )
    lines: list[Line] = []
    h_ext = None
    if marker.hfunction is not None:
        h_ext = _h_extension(marker.hfunction.upper())
    tag = marker.comment_tag
    max_lines, max_marks = limits.max_lines, limits.max_marked_lines
    max_words = limits.max_words_per_line
    marks = 0
    offset = 0
    for m in _LINE.finditer(text):
        whole = m.group(0)
        if not whole:
            break
        line_no = len(lines) + 1
        if max_lines is not None and line_no > max_lines:
            raise NcLimitError(
                "lines", max_lines, f"program has more than {max_lines} lines", status=413
            )
        if line_no % _CHECK_EVERY == 0:
            check_deadline(deadline, f"parse, line {line_no}")
        eol = m.group(1)
        body = whole[: len(whole) - len(eol)]
        ce = comment_start(body)
        code = body[:ce]
        words, stmts = tokenize(code, max_words=max_words, line_no=line_no)
        bn_m = _BLOCKNO.match(code)
        bn = None
        if bn_m is not None and len(bn_m.group(1).lstrip("0")) <= _MAX_BLOCK_DIGITS:
            bn = int(bn_m.group(1))
        mark = None
        if h_ext is not None:
            for w in words:
                if _is_h(w) and _h_extension(w.address) == h_ext:
                    mark = _h_mark(w)
                    break
        if mark is None and tag is not None and ce < len(body):
            mark = _comment_mark(body[ce + 1 :], tag)
            if mark is not None and mark.point_id is None and mark.detail == "comment tag":
                # No id in the tag: the block number, else the line number, names the point.
                if bn_m is None:
                    mark = replace(mark, point_id=line_no)
                elif bn is not None and bn <= MAX_POINT_ID:
                    mark = replace(mark, point_id=bn)
                else:
                    mark = replace(mark, detail=f"block number above {MAX_POINT_ID}")
        if mark is not None:
            marks += 1
            if max_marks is not None and marks > max_marks:
                raise NcLimitError(
                    "marked_lines",
                    max_marks,
                    f"program has more than {max_marks} marked lines",
                    status=413,
                    line_no=line_no,
                )
        lines.append(
            Line(
                line_no=line_no,
                offset=offset,
                text=body,
                eol=eol,
                code_end=ce,
                words=tuple(words),
                keywords=frozenset(s.name for s in stmts),
                block_number=bn,
                mark=mark,
                statements=tuple(stmts),
            )
        )
        offset += len(whole)
    return Program(text=text, lines=tuple(lines), marker=marker)


def strip_coordinates(line_text: str, words: tuple[str, ...] | list[str]) -> str:
    """The line with the given coordinate words removed and the code's blanks collapsed (for
    checks that a rewrite touched nothing else); the comment is kept as it is."""
    code_end = comment_start(line_text)
    code = line_text[:code_end]
    ws, _ = tokenize(code)
    for w in sorted((w for w in ws if w.address in words), key=lambda w: w.start, reverse=True):
        code = code[: w.start] + code[w.end :]
    return " ".join(code.split()) + line_text[code_end:]
