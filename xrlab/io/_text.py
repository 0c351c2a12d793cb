"""The tolerant line-table parser every text reader in :mod:`xrlab.io` is built on.

One pass classifies every line of a file as blank, comment, header or data, parses the data
fields, and counts whatever it refuses in a :class:`~xrlab.io.report.LoadReport`. The policies
(shared by all readers, stated here once):

encoding
    UTF-8; a UTF-8 BOM is skipped; a UTF-16 BOM switches to UTF-16; other undecodable bytes are
    read as Latin-1 (noted). NUL bytes mean a binary file: refused.
line ends
    ``\\n``, ``\\r\\n`` and lone ``\\r`` (old Mac) files. A last line without a newline counts.
blank
    Empty or whitespace-only lines, and separator-only lines such as ``,,,,,,`` (a spreadsheet's
    empty row).
comment
    Lines starting with ``#`` (after leading whitespace), except a header written as a comment.
header
    Before the first data line, one line with the data's field count (a leading ``#`` removed)
    that contains a non-number. Any quoting.
fields
    Split on the separator (any run of whitespace when it is None); surrounding whitespace and
    quotes (``"`` or ``'``) are removed from every field.
decimal comma (when the reader allows it)
    With ``;`` separators, ``1,5`` is read as 1.5. With ``,`` separators, a line with exactly
    twice the expected fields whose pairs look like ``<int>,<digits>`` is re-joined (the C#
    culture bug). Counted in ``repaired["comma_decimal"]``.
numbers
    The grammar of C's ``strtod`` for decimal text, the same in every text format:
    ``[+-]? (digits [. digits?] | . digits) ([eE] [+-]? digits)?`` with ASCII digits only
    (:data:`NUMBER_RE`). Python's ``float()`` (and so evo, which reads with it) also takes
    ``0_5`` (= 5.0), Arabic-Indic or full-width digits, or inner spaces; no trajectory writer
    produces those, so such a field is not a number (``unparseable_number``). Integer columns
    (nanoseconds, .NET ticks) use the same grammar (see ``int_cols``).
nan
    A row with an empty, NaN or infinite field is dropped (``refused["nan"]``). The non-finite
    spellings recognised (:data:`NONFINITE_RE`, any case, optional sign) are the ones real
    writers print: ``nan``, ``inf``, ``infinity`` (C/C++ streams, numpy, Python), ``NaN``,
    ``Infinity``, ``∞`` (C#/.NET, so Unity logs). They are decided once for every format: each
    format here is written by one of those runtimes, and a NaN row means "no pose", never a
    value.
bad lines
    A data line with the wrong field count or a field that is not a number: with
    ``on_bad_lines="raise"`` (default) the reader raises :class:`~xrlab.errors.FormatError` naming
    the first such line; with ``"skip"`` they are dropped and counted.
truncated last line
    A last data line with fewer fields than expected, or whose last field does not parse, is
    dropped under both policies (``refused["truncated_last_line"]``): loggers killed mid-write
    leave one.
junk after data
    Lines after the last good data line that are not blank or comments (e.g. a spreadsheet's
    residue) are counted as ``refused["junk_after_data"]``, unless they are only NaN rows
    (counted as ``nan``) or a single truncated line. Under ``on_bad_lines="raise"`` only a short
    trailer is dropped (:func:`max_trailer_lines`: at most :data:`TRAILER_MAX_LINES` lines and
    1 % of the data lines); a longer one raises :class:`~xrlab.errors.FormatError` naming the
    first junk line. ``on_bad_lines="skip"`` drops any trailer (said in the report's notes).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation
from itertools import chain
from pathlib import Path

import numpy as np

from xrlab.errors import FormatError, XrlabError
from xrlab.io.report import LoadReport

__all__ = []

BAD_LINE_POLICIES = ("raise", "skip")
_INT64_MAX = np.iinfo(np.int64).max
#: a decimal number as C's strtod reads it, ASCII digits only (no ``_``, no other scripts' digits)
NUMBER_RE = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
#: the non-finite spellings real writers print (C, numpy, Python, C#); the row is dropped as ``nan``
NONFINITE_RE = re.compile(r"[+-]?(?:nan|inf|infinity|\u221e)", re.IGNORECASE)
#: an integer field: optional sign, ASCII digits
INT_RE = re.compile(r"[+-]?[0-9]+")
_PAIR_TAIL = re.compile(r"^[0-9]+([eE][+-]?[0-9]+)?$")

#: Under the default ``on_bad_lines="raise"``, a file may end with at most this many junk lines
#: (and at most 1 % of its data lines, but always 1): real files have such trailers (the EuRoC
#: IMU spreadsheet export in ``data/real`` ends with 5, evo's test files with none or 1), while
#: half a file of unreadable rows is not a trailer but a broken file. See :func:`max_trailer_lines`.
TRAILER_MAX_LINES = 5


def max_trailer_lines(n_data):
    """Junk lines a file with ``n_data`` good data lines may end with under the strict default:
    ``min(TRAILER_MAX_LINES, max(1, n_data // 100))`` (5 lines and 1 % of the data, at least 1)."""
    return min(TRAILER_MAX_LINES, max(1, int(n_data) // 100))


def parse_number(tok):
    """``tok`` as a float by the format grammar (module doc): NaN for a non-finite spelling,
    ``ValueError`` for anything else that is not :data:`NUMBER_RE`."""
    if NUMBER_RE.fullmatch(tok):
        return float(tok)
    if NONFINITE_RE.fullmatch(tok):
        return float("nan")
    raise ValueError(f"not a number: {tok!r}")


@dataclass
class Lines:
    """A decoded text file split into lines (line ends removed)."""

    path: str
    lines: list
    ends_with_newline: bool
    notes: list = field(default_factory=list)


def load_lines(path, *, max_bytes=None):
    """Read ``path`` as text lines (see module doc for encodings and line ends).

    ``max_bytes`` reads only the beginning (for format detection); the last line may then be cut.
    """
    p = Path(path)
    try:
        if p.is_dir():
            raise FormatError(p, None, "is a folder, not a file (a ROS 2 bag folder? pass format='bag')")
        with open(p, "rb") as f:
            raw = f.read() if max_bytes is None else f.read(max_bytes)
    except FormatError:
        raise
    except OSError as e:
        raise FormatError(p, None, f"cannot read: {e.strerror or e}") from None
    notes = []
    if raw.startswith(b"\xef\xbb\xbf"):
        raw = raw[3:]
        notes.append("UTF-8 byte-order mark skipped")
        text = _decode(raw, notes)
    elif raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        try:
            text = raw.decode("utf-16")
        except UnicodeDecodeError:
            raise FormatError(p, None, "starts with a UTF-16 byte-order mark but is not valid UTF-16; "
                              "re-save as UTF-8") from None
        notes.append("UTF-16 file (byte-order mark)")
    else:
        text = _decode(raw, notes)
    if "\x00" in text:
        raise FormatError(p, None, "contains NUL bytes: a binary file, not text (a ROS bag? pass format='bag')")
    if "\n" not in text and "\r" in text:
        text = text.replace("\r", "\n")
        notes.append("old-Mac CR line ends")
    ends = text.endswith("\n")
    lines = text.split("\n") if text else []
    if ends:
        lines.pop()
    if any(s.endswith("\r") for s in lines[:1000]):
        notes.append("CRLF line ends")
    lines = [s[:-1] if s.endswith("\r") else s for s in lines]
    return Lines(str(p), lines, ends, notes)


def _decode(raw, notes):
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        notes.append(f"not valid UTF-8 (byte {e.start}); read as Latin-1")
        return raw.decode("latin-1")


def split_fields(line, sep):
    """Split one line: ``sep=None`` is any whitespace run. Whitespace and quotes stripped."""
    toks = line.split() if sep is None else [f.strip() for f in line.split(sep)]
    if '"' in line or "'" in line:
        toks = [_unquote(f) for f in toks]
    return toks


def _unquote(f):
    while len(f) >= 2 and f[0] == f[-1] and f[0] in "\"'":
        f = f[1:-1].strip()
    return f


def is_number(tok):
    """True when ``tok`` is a number of the format grammar (finite or a non-finite spelling)."""
    return bool(NUMBER_RE.fullmatch(tok) or NONFINITE_RE.fullmatch(tok))


def sniff_sep(lines, limit=50):
    """Guess the separator from the first non-blank, non-comment lines: ';', ',' or None."""
    sample = [s for s in lines[:limit * 4] if s.strip() and not s.lstrip().startswith("#")][:limit]
    if not sample:
        return None
    if all(";" in s for s in sample):
        return ";"
    if sum("," in s for s in sample) >= max(1, len(sample) // 2):
        return ","
    return None  # whitespace, tabs included


def is_blank(line, sep):
    s = line.strip()
    if not s:
        return True
    if sep is not None and sep != " ":
        return not s.replace(sep, "").strip()
    return False


@dataclass
class Table:
    """Result of :func:`parse_table`: the good data rows, their line numbers, the report."""

    values: np.ndarray  # (n, ncols) float64 (int columns too, as float)
    ints: dict  # column index -> (n,) int64 exact values
    line_no: np.ndarray  # (n,) 1-based
    header: list  # header fields or None
    ncols: int
    report: LoadReport
    lines: Lines
    text: dict = field(default_factory=dict)  # text column -> list of str (good rows)
    data_line_no: np.ndarray = None  # 1-based numbers of every data-candidate line (good or refused)


def parse_table(src, fmt, *, ncols=None, sep="auto", int_cols=(), header="auto", comma_decimal=False,
                on_bad_lines="raise", fix_hint="", expect="", use_cols=None, text_cols=(), allowed_ncols=()):
    """Classify and parse every line of ``src`` (a path or :class:`Lines`).

    Parameters
    ----------
    ncols : int or None
        Expected field count; None infers it from the header or the data's most common count.
    sep : str or None or "auto"
        Field separator; None = any whitespace; "auto" sniffs ``;``, ``,`` or whitespace.
    int_cols : sequence of int
        Columns parsed as exact int64 (nanoseconds, .NET ticks). Integral values written in
        scientific or decimal notation are accepted and counted as repaired.
    header : {"auto", "none"}
        "auto": an optional header line is recognised; "none": every line is data.
    comma_decimal : bool
        Allow the decimal-comma repairs (module doc).
    on_bad_lines : {"raise", "skip"}
        What to do with malformed data lines that are not the file's tail.
    fix_hint : str
        Appended to error messages (what to do).
    expect : str
        Human description of the expected line, for messages (e.g. "t x y z qx qy qz qw").
    use_cols : sequence of int or None
        Only these columns are parsed as numbers (the others must exist but may hold anything);
        None = all columns not in ``text_cols``.
    text_cols : sequence of int
        Columns kept as text (``Table.text[c]``, one string per good row).
    allowed_ncols : sequence of int
        When inferring ``ncols`` from data lines (no header), only these counts are candidates.
    """
    if on_bad_lines not in BAD_LINE_POLICIES:
        raise XrlabError(f"on_bad_lines must be one of {BAD_LINE_POLICIES}, got {on_bad_lines!r}")
    L = src if isinstance(src, Lines) else load_lines(src)
    lines = L.lines
    rep = LoadReport(path=L.path, format=fmt, lines_total=len(lines))
    rep.notes.extend(L.notes)
    if sep == "auto":
        sep = sniff_sep(lines)
    int_cols = tuple(int_cols)

    kind, toks_all, header_fields = _classify_lines(lines, sep, header, ncols)
    rep.blank = int((kind == 1).sum())
    rep.comment = int((kind == 2).sum())
    rep.header = int((kind == 3).sum())
    cand = np.nonzero(kind == 0)[0]
    ncols, header_fields = _infer_ncols(lines, kind, toks_all, cand, header_fields, ncols, allowed_ncols, rep)
    good_idx, good_toks, status = _check_field_counts(cand.tolist(), toks_all, ncols, sep, comma_decimal,
                                                      expect, rep)

    text_cols = tuple(text_cols)
    if use_cols is None:
        use_cols = tuple(c for c in range(ncols) if c not in text_cols)
    use_cols = tuple(use_cols)
    values, ints, ok, st2 = _to_numbers(good_toks, ncols, int_cols, rep, np.asarray(good_idx, dtype=np.int64),
                                        use_cols)
    text = {c: [good_toks[k][c] for k in np.nonzero(ok)[0]] for c in text_cols}
    good_idx = np.asarray(good_idx, dtype=np.int64)
    for k, (reason, msg) in st2.items():
        status[int(good_idx[k])] = (reason, msg)
    good_idx = good_idx[ok]
    values = values[ok]
    ints = {c: v[ok] for c, v in ints.items()}

    last_good = int(good_idx[-1]) if len(good_idx) else -1
    _classify_tail(status, last_good, kind, toks_all, ncols, L, rep)
    _raise_on_bad_mid_lines(L.path, lines, status, on_bad_lines, fix_hint)
    _trailer_policy(L.path, lines, status, len(good_idx), last_good, on_bad_lines, rep)
    by_reason = {}
    for i, (r, _) in status.items():
        by_reason.setdefault(r, []).append(i + 1)
    for r, ls in sorted(by_reason.items()):
        rep.refuse(r, sorted(ls))
    return Table(values, ints, good_idx + 1, header_fields, ncols, rep, L, text, cand + 1)


def _classify_lines(lines, sep, header, ncols):
    """Pass 1: the kind of every line (uint8: 0 data candidate, 1 blank, 2 comment, 3 header),
    the fields of every data candidate (None for the others) and the header's fields (or None).
    A header is the first non-numeric line of more than one field (``ncols`` of them when
    given) before any data, commented with ``#`` or not, unless ``header == "none"``."""
    n_lines = len(lines)
    kind = bytearray(n_lines)
    toks_all = [None] * n_lines
    header_fields = None
    seen_data = False
    sep_blank = sep is not None and sep != " "
    for i, s in enumerate(lines):
        st = s.lstrip()
        if not st or (sep_blank and not st.replace(sep, "").strip()):
            kind[i] = 1
            continue
        if st[0] == "#":
            if not seen_data and header_fields is None and header != "none":
                body = st.lstrip("#")
                toks = split_fields(body, sep)
                if toks and not all(is_number(x) for x in toks) and (ncols is None or len(toks) == ncols) \
                        and len(toks) > 1:
                    header_fields = toks
                    kind[i] = 3
                    continue
            kind[i] = 2
            continue
        toks = split_fields(s, sep)
        if not seen_data and header_fields is None and header != "none" and len(toks) > 1 \
                and (ncols is None or len(toks) == ncols) and not any(is_number(x) for x in toks):
            header_fields = toks
            kind[i] = 3
            continue
        seen_data = True
        toks_all[i] = toks
    return np.frombuffer(bytes(kind), dtype=np.uint8).copy(), toks_all, header_fields


def _infer_ncols(lines, kind, toks_all, cand, header_fields, ncols, allowed_ncols, rep):
    """``(ncols, header_fields)``: the given count, else the header's, else the most common count
    of the first 200 candidate lines (among ``allowed_ncols`` when given; a tie goes to the
    earliest). A ``#`` header whose field count is not the data's modal count is demoted to a
    comment (``kind`` and ``rep`` updated in place)."""
    if ncols is not None:
        return ncols, header_fields
    counts = np.array([len(toks_all[i]) for i in cand[:200]]) if len(cand) else None
    if header_fields is not None and len(cand):
        vals, cnt = np.unique(counts, return_counts=True)
        modal = int(vals[np.argmax(cnt)])
        hi = int(np.nonzero(kind == 3)[0][0])
        if modal != len(header_fields) and lines[hi].lstrip().startswith("#"):
            kind[hi] = 2  # a comment that merely looked like column names
            rep.header, rep.comment = 0, rep.comment + 1
            header_fields = None
    if header_fields is not None:
        return len(header_fields), header_fields
    if not len(cand):
        return 0, header_fields
    if allowed_ncols:
        counts = counts[np.isin(counts, allowed_ncols)]
    if not len(counts):
        return int(allowed_ncols[0]), header_fields
    vals, cnt = np.unique(counts, return_counts=True)
    top = set(vals[cnt == cnt.max()].tolist())
    return int(next(c for c in counts if c in top)), header_fields


def _check_field_counts(cand_list, toks_all, ncols, sep, comma_decimal, expect, rep):
    """Pass 2: ``(good_idx, good_toks, status)``: the candidate lines with ``ncols`` fields (after
    the decimal-comma repairs, counted in ``rep``) and ``status`` (line index -> (reason,
    message)) for the ``wrong_field_count`` ones."""
    status = {}
    if not (sep == ";" and comma_decimal) and all(len(toks_all[i]) == ncols for i in cand_list):
        return cand_list, [toks_all[i] for i in cand_list], status  # the common case: nothing to check
    good_idx = []
    good_toks = []
    n_comma = []
    for i in cand_list:
        toks = toks_all[i]
        n = len(toks)
        if sep == ";" and comma_decimal and any("," in x for x in toks):
            toks = [x.replace(",", ".") for x in toks]
            n_comma.append(i)
        if n != ncols:
            if comma_decimal and sep == "," and n == 2 * ncols and _pairs_ok(toks):
                toks = [toks[2 * k] + "." + toks[2 * k + 1] for k in range(ncols)]
                n_comma.append(i)
            else:
                more = " (a decimal-comma culture bug? some values without decimals make the count ambiguous)" \
                    if comma_decimal and sep == "," and ncols < n < 2 * ncols + 1 else ""
                status[i] = ("wrong_field_count", f"{n} field{'s' if n != 1 else ''}, expected {ncols}"
                             f"{' (' + expect + ')' if expect else ''}{more}")
                continue
        good_idx.append(i)
        good_toks.append(toks)
    if n_comma:
        rep.repair("comma_decimal", np.asarray(n_comma) + 1)
        rep.notes.append("decimal commas read as points (culture-dependent writer)")
    return good_idx, good_toks, status


def _classify_tail(status, last_good, kind, toks_all, ncols, L, rep):
    """Re-file the refused lines after the last good one (in ``status``, in place): all NaN stays
    ``nan``; one cut-looking last line is ``truncated_last_line``; anything else there is
    ``junk_after_data`` (judged by :func:`_trailer_policy`)."""
    tail = sorted(i for i in status if i > last_good)
    if not tail:
        return
    if {status[i][0] for i in tail} == {"nan"}:
        return
    if len(tail) == 1 and tail[0] == _last_nonblank(kind) \
            and _looks_truncated(toks_all[tail[0]], ncols, status[tail[0]]):
        i = tail[0]
        status[i] = ("truncated_last_line", status[i][1])
        if not L.ends_with_newline:
            rep.notes.append("the last line has no newline: the writer was stopped mid-line")
        return
    for i in tail:
        status[i] = ("junk_after_data", status[i][1])


def _raise_on_bad_mid_lines(path, lines, status, on_bad_lines, fix_hint):
    """Under ``on_bad_lines="raise"``, a FormatError at the first malformed line before the tail."""
    bad_mid = sorted(i for i, (r, _) in status.items() if r in ("wrong_field_count", "unparseable_number"))
    if bad_mid and on_bad_lines == "raise":
        i = bad_mid[0]
        others = f" ({len(bad_mid)} such lines)" if len(bad_mid) > 1 else ""
        hint = fix_hint or "fix the line, or pass on_bad_lines='skip' to drop and count malformed lines"
        raise FormatError(path, i + 1, f"{status[i][1]}{others}: {_clip(lines[i])!r}; {hint}")


def _trailer_policy(path, lines, status, n_data, last_good, on_bad_lines, rep):
    """Refuse a ``junk_after_data`` trailer longer than :func:`max_trailer_lines` under "raise"."""
    junk = sorted(i for i, (r, _) in status.items() if r == "junk_after_data")
    if not junk:
        return
    allowed = max_trailer_lines(n_data)
    if len(junk) <= allowed:
        return
    if on_bad_lines == "raise":
        i = junk[0]
        raise FormatError(
            path, i + 1,
            f"{len(junk)} unreadable lines after the last data line (line {last_good + 1}), more than the "
            f"{allowed}-line trailer a file with {n_data} data lines may end with; the first: "
            f"{_clip(lines[i])!r} ({status[i][1]}). Is the file cut or two files joined? If the rest "
            "is residue, pass on_bad_lines='skip' (command line: --on-bad-lines skip) to drop and count it")
    rep.notes.append(f"{len(junk)} junk lines after the data dropped: more than the {allowed}-line trailer "
                     "allowed by default (on_bad_lines='skip')")


def _clip(s, n=80):
    return s if len(s) <= n else s[:n] + "..."


def _last_nonblank(kind):
    nz = np.nonzero(kind != 1)[0]
    return int(nz[-1]) if len(nz) else -1


def _looks_truncated(toks, ncols, st):
    if toks is None:
        return False
    reason, _ = st
    if reason == "wrong_field_count":
        return len(toks) < ncols
    if reason == "unparseable_number":
        return True
    return False


def _pairs_ok(toks):
    return all(INT_RE.fullmatch(toks[2 * k]) and _PAIR_TAIL.match(toks[2 * k + 1]) for k in range(len(toks) // 2))


def _to_numbers(toks, ncols, int_cols, rep, idx, use_cols):
    """Convert the token rows: fast vectorised path, per-line fallback when it fails."""
    int_cols = tuple(c for c in int_cols if c in use_cols)
    n = len(toks)
    values = np.full((n, ncols), np.nan)
    ints = {c: np.zeros(n, dtype=np.int64) for c in int_cols}
    ok = np.ones(n, bool)
    status = {}
    if n == 0 or ncols == 0:
        return values, ints, ok if n else np.zeros(0, bool), status
    # Python's float()/int() on the tokens: exact (round-trip) and faster than numpy's str casts.
    # They accept more than the grammar only with "_" or non-ASCII characters (or whitespace,
    # stripped by the split): text without them goes the fast way, the rest token by token.
    fast = _plain_ascii(toks, use_cols)
    try:
        if not fast:
            raise ValueError
        fcols = [c for c in use_cols if c not in int_cols]
        if fcols and len(fcols) == ncols:
            values[:] = np.fromiter(map(float, chain.from_iterable(toks)), np.float64, n * ncols).reshape(n, ncols)
        else:
            for c in fcols:
                values[:, c] = np.fromiter(map(float, (r[c] for r in toks)), np.float64, n)
        for c in int_cols:
            iv = list(map(int, (r[c] for r in toks)))
            ints[c] = np.array(iv, dtype=np.int64)
            values[:, c] = ints[c].astype(np.float64)
    except (ValueError, OverflowError, TypeError):
        fast = False
    if fast:
        bad = ~np.isfinite(values[:, list(use_cols)]).all(axis=1)
        for k in np.nonzero(bad)[0]:
            ok[k] = False
            status[int(k)] = ("nan", "NaN, inf or empty field")
        return values, ints, ok, status
    sci_lines, float_int_lines = [], []
    for k, row in enumerate(toks):
        reason = None
        for c in use_cols:
            tok = row[c]
            if c in int_cols:
                v, kind = _parse_int(tok)
                if kind == "nan":
                    reason = reason or ("nan", f"field {c + 1} is empty or not finite")
                    continue
                if kind == "bad":
                    reason = ("unparseable_number", f"field {c + 1} {_clip(tok, 30)!r} is not an integer")
                    break
                if kind == "sci":
                    sci_lines.append(k)
                elif kind == "float":
                    float_int_lines.append(k)
                ints[c][k] = v
                values[k, c] = float(v)
            else:
                if not tok:
                    reason = reason or ("nan", f"field {c + 1} is empty")
                    continue
                try:
                    v = parse_number(tok)
                except ValueError:
                    reason = ("unparseable_number", f"field {c + 1} {_clip(tok, 30)!r} is not a number")
                    break
                if not np.isfinite(v):
                    reason = reason or ("nan", f"field {c + 1} is {tok!r}")
                values[k, c] = v
        if reason is not None:
            ok[k] = False
            status[k] = reason
    if sci_lines:
        ks = sorted(set(sci_lines) & set(np.nonzero(ok)[0].tolist()))
        rep.repair("scientific_ns", idx[ks] + 1)
        if ks:
            digits = _sig_digits(toks[ks[0]][int_cols[0]]) if int_cols else None
            rep.notes.append(
                "integer stamps written in scientific notation (a spreadsheet export?)"
                + (f": {digits} significant digits, so the stamps are rounded" if digits else ""))
    if float_int_lines:
        ks = sorted(set(float_int_lines) & set(np.nonzero(ok)[0].tolist()))
        rep.repair("float_formatted_int", idx[ks] + 1)
    return values, ints, ok, status


def _plain_ascii(toks, use_cols):
    """True when no parsed field holds ``_`` or a non-ASCII character (module doc, numbers)."""
    if len(use_cols) == (len(toks[0]) if toks else 0):
        text = "".join(chain.from_iterable(toks))
    else:
        text = "".join(r[c] for r in toks for c in use_cols)
    return text.isascii() and "_" not in text


def _sig_digits(tok):
    m = re.match(r"^[+-]?(\d*)\.?(\d*)[eE]", tok)
    if not m:
        return None
    return len((m.group(1) + m.group(2)).lstrip("0"))


def _parse_int(tok):
    """-> (value, kind) with kind in int/sci/float/nan/bad."""
    if not tok:
        return 0, "nan"
    if INT_RE.fullmatch(tok):
        v = int(tok)
        return (v, "int") if abs(v) <= _INT64_MAX else (0, "bad")
    if NONFINITE_RE.fullmatch(tok):
        return 0, "nan"
    if not NUMBER_RE.fullmatch(tok):
        return 0, "bad"
    try:
        d = Decimal(tok)
    except (InvalidOperation, ValueError):
        return 0, "bad"
    if not d.is_finite():
        return 0, "nan"
    try:
        if d != d.to_integral_value():
            return 0, "bad"
        v = int(d)
    except (InvalidOperation, ValueError, OverflowError):
        return 0, "bad"
    if abs(v) > _INT64_MAX:
        return 0, "bad"
    return v, ("sci" if "e" in tok.lower() else "float")


def seconds_from_int(ns, per_second):
    """Exact integer counts (ns, ticks...) to float64 seconds, splitting whole and fractional parts."""
    ns = np.asarray(ns, dtype=np.int64)
    whole = ns // per_second
    frac = ns - whole * per_second
    return whole.astype(np.float64) + frac.astype(np.float64) / per_second


def nanoseconds_from_seconds(t):
    """float64 seconds to exact int64 nanoseconds: the whole second, plus its fraction rounded to
    1 ns (the inverse of ``seconds_from_int(ns, 10**9)`` to 1 ns; EuRoC files and bag stamps)."""
    t = np.asarray(t, dtype=np.float64)
    sec = np.floor(t)
    return sec.astype(np.int64) * 10 ** 9 + np.round((t - sec) * 1e9).astype(np.int64)
