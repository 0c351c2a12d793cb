"""The readers' number grammar, the junk-trailer rule and KITTI frame identity.

- Numbers: what C's strtod reads as a decimal (ASCII digits) is read exactly as Python reads
  it; what only Python's ``float()`` takes (``0_5``, other scripts' digits) is refused as
  ``unparseable_number``, with the line; the non-finite spellings are counted as ``nan``.
- Trailer: under the default ``on_bad_lines="raise"`` a file may end with at most
  ``max_trailer_lines(n)`` junk lines; beyond, a FormatError names the file, the first junk line
  and the option; ``on_bad_lines="skip"`` drops any trailer and says so in the report.
- KITTI: a frame refused in one file drops that frame only; later pairs keep their identity.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from xrlab import io
from xrlab.errors import AssociationError, FormatError
from xrlab.io._text import (TRAILER_MAX_LINES, max_trailer_lines, nanoseconds_from_seconds, parse_number,
                            seconds_from_int)
from xrlab.core.metrics import ape
from xrlab.core.associate import associate_by_index

ROW = "{t} 1.5 -2.25 0.125 0 0 0 1"
DIGITS = "0123456789"
#: digits Python's float() reads but no trajectory writer writes
FOREIGN_DIGITS = ["\u0660\u0661\u0662\u0663\u0664\u0665\u0666\u0667\u0668\u0669",  # Arabic-Indic
                  "\uff10\uff11\uff12\uff13\uff14\uff15\uff16\uff17\uff18\uff19",  # full-width
                  "\u0966\u0967\u0968\u0969\u096a\u096b\u096c\u096d\u096e\u096f"]  # Devanagari


def tum_file(path, xs, *, tail=""):
    """A TUM file whose x column holds the tokens ``xs`` (t = 0, 1, 2...)."""
    path.write_text("".join(f"{k} {x} 0 0 0 0 0 1\n" for k, x in enumerate(xs)) + tail, encoding="utf-8")
    return path


@st.composite
def decimals(draw):
    """Tokens of the strtod decimal grammar: [+-] (d+[.d*] | .d+) [(e|E)[+-]d+]."""
    sign = draw(st.sampled_from(["", "+", "-"]))
    int_part = draw(st.text(DIGITS, min_size=0, max_size=12))
    frac = draw(st.one_of(st.none(), st.text(DIGITS, min_size=0, max_size=12)))
    if not int_part and not frac:
        int_part = "0"
    mant = int_part + ("" if frac is None else "." + frac)
    exp = draw(st.one_of(st.just(""), st.builds(lambda e, s, d: e + s + d, st.sampled_from("eE"),
                                                 st.sampled_from(["", "+", "-"]), st.text(DIGITS, min_size=1,
                                                                                          max_size=2))))
    return sign + mant + exp


@settings(max_examples=150, deadline=None, derandomize=True)
@given(tok=decimals())
def test_grammar_numbers_read_exactly(tmp_path_factory, tok):
    v = float(tok)
    tr, rep = io.read_with_report(tum_file(tmp_path_factory.mktemp("g") / "a.txt", ["0", tok, "2"]), "tum")
    if np.isfinite(v):  # 1e99 is finite; 9e999 overflows to inf and is a NaN row
        assert rep.data_lines_kept == 3 and tr.positions[1, 0] == v
    else:
        assert rep.refused == {"nan": 1}
    assert parse_number(tok) == v or not np.isfinite(v)


@st.composite
def python_only_numbers(draw):
    """Tokens float() accepts that the grammar refuses: an underscore between digits, or
    digits of another script."""
    a = draw(st.text(DIGITS, min_size=1, max_size=6))
    b = draw(st.text(DIGITS, min_size=1, max_size=6))
    if draw(st.booleans()):
        tok = a + "_" + b
    else:
        script = draw(st.sampled_from(FOREIGN_DIGITS))
        tok = "".join(script[int(c)] for c in a) + "." + b
    assert np.isfinite(float(tok))  # Python reads it ...
    return tok


@settings(max_examples=60, deadline=None, derandomize=True)
@given(tok=python_only_numbers(), where=st.integers(0, 4))
def test_python_only_numbers_refused(tmp_path_factory, tok, where):
    xs = ["0.5"] * 5
    xs[where] = tok
    p = tum_file(tmp_path_factory.mktemp("g") / "a.txt", xs)
    if where < 4:  # ... but not a reader: a clear error naming the line
        with pytest.raises(FormatError, match="is not a number") as ei:
            io.read(p, "tum")
        assert ei.value.line == where + 1
    tr, rep = io.read_with_report(p, "tum", on_bad_lines="skip")
    reason = "unparseable_number" if where < 4 else "truncated_last_line"  # a bad last field: a cut line
    assert rep.refused == {reason: 1} and len(tr) == 4 and rep.examples[reason] == [where + 1]
    with pytest.raises(ValueError):
        parse_number(tok)


@pytest.mark.parametrize("tok", ["nan", "-nan", "NaN", "inf", "-inf", "+Infinity", "INF", "\u221e", "-\u221e"])
def test_nonfinite_spellings_are_nan_rows(tmp_path, tok):
    tr, rep = io.read_with_report(tum_file(tmp_path / "a.txt", ["0", tok, "2"]), "tum")
    assert rep.refused == {"nan": 1} and len(tr) == 2


@pytest.mark.parametrize("tok", ["1_403636580838555648", "\u0661403636580838555648", "0x1403", "1e", "--1"])
def test_integer_column_grammar(tmp_path, tok):
    p = tmp_path / "gt.csv"
    p.write_text("#timestamp,px,py,pz,qw,qx,qy,qz\n1403636580833555456,0,0,0,1,0,0,0\n"
                 f"{tok},0,0,0,1,0,0,0\n1403636580843555584,0,0,0,1,0,0,0\n", encoding="utf-8")
    with pytest.raises(FormatError, match="not an integer") as ei:
        io.read(p, "euroc")
    assert ei.value.line == 3


def test_detect_and_named_csv_use_the_grammar(tmp_path):
    p = tum_file(tmp_path / "a.txt", ["\u221e", "1", "2"])  # float() refuses the infinity sign
    assert io.detect_format(p)[0] == "tum"
    q = tmp_path / "named.csv"
    q.write_text("t,x,y,z,qx,qy,qz,qw\n0_5,0,0,0,0,0,0,1\n1,0,0,0,0,0,0,1\n2,0,0,0,0,0,0,1\n")
    with pytest.raises(FormatError, match="not a number"):
        io.read(q, "csv")


# ----------------------------------------------------------------------------- trailer rule
JUNK = "the residue of a spreadsheet export with ten fields here"  # more fields than a TUM row: never a cut line


def test_max_trailer_lines():
    assert [max_trailer_lines(n) for n in (0, 1, 199, 200, 399, 450, 10 ** 6)] == [1, 1, 1, 2, 3, 4, 5]
    assert max(max_trailer_lines(n) for n in range(0, 100000, 97)) == TRAILER_MAX_LINES


@settings(max_examples=80, deadline=None, derandomize=True)
@given(n=st.integers(1, 700), k=st.integers(0, 2 * TRAILER_MAX_LINES), blank_between=st.booleans())
def test_trailer_rule(tmp_path_factory, n, k, blank_between):
    p = tmp_path_factory.mktemp("t") / "a.txt"
    tail = ("\n" if blank_between else "") + "".join(f"{JUNK}\n" for _ in range(k))
    tum_file(p, ["0.5"] * n, tail=tail)
    allowed = max_trailer_lines(n)
    if k <= allowed:
        tr, rep = io.read_with_report(p, "tum")
        assert len(tr) == n and rep.refused.get("junk_after_data", 0) == k
    else:
        with pytest.raises(FormatError) as ei:
            io.read(p, "tum")
        e = ei.value
        assert e.path == str(p) and e.line == n + 1 + blank_between
        assert f"{k} unreadable lines" in e.message and f"{allowed}-line trailer" in e.message
        assert "on_bad_lines='skip'" in e.message and "--on-bad-lines skip" in e.message
    tr, rep = io.read_with_report(p, "tum", on_bad_lines="skip")
    rep.check()
    assert len(tr) == n and rep.refused.get("junk_after_data", 0) == k
    assert any("junk lines after the data dropped" in s for s in rep.notes) == (k > allowed)


def test_half_a_file_of_junk_is_refused_on_the_command_line(tmp_path, capsys):
    from xrlab.cli import main

    good = tum_file(tmp_path / "good.txt", [str(0.01 * k) for k in range(40)])
    half = tum_file(tmp_path / "half.txt", [str(0.01 * k) for k in range(20)],
                    tail="".join(f"{JUNK}\n" for _ in range(20)))
    assert main(["ape", str(good), str(half)]) == 2
    err = capsys.readouterr().err
    assert "half.txt:21" in err and "--on-bad-lines skip" in err and "Traceback" not in err
    assert main(["ape", str(good), str(half), "--on-bad-lines", "skip", "--json"]) == 0
    out, err = capsys.readouterr()
    assert '"n": 20' in out and "junk_after_data: 20" in err


# ----------------------------------------------------------------------------- KITTI frames
def kitti_rows(n, seed=0):
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    R = Rotation.random(n, random_state=seed).as_matrix()
    t = rng.normal(size=(n, 3))
    return [" ".join(repr(float(x)) for x in np.column_stack([R[k], t[k][:, None]]).reshape(-1)) for k in range(n)]


def test_kitti_refused_frame_keeps_later_pairs(tmp_path):
    rows = kitti_rows(60)
    a = tmp_path / "a.txt"
    a.write_text("\n".join(rows) + "\n")
    broken = list(rows)
    broken[10] = " ".join(["nan"] * 12)  # dropped under every policy
    broken[30] = "1 2 3"  # malformed: refused under 'raise', dropped under 'skip'
    b = tmp_path / "b.txt"
    b.write_text("\n".join(broken) + "\n")
    with pytest.raises(FormatError) as ei:
        io.read(b, "kitti")
    assert ei.value.line == 31
    ra = io.read(a, "kitti")
    rb = io.read(b, "kitti", on_bad_lines="skip")
    assert len(rb) == 58
    r, e = associate_by_index(ra, rb)
    np.testing.assert_array_equal(r.timestamps, e.timestamps)  # frame numbers pair with themselves
    assert 10 not in r.timestamps and 30 not in r.timestamps and len(r) == 58
    res = ape(r, e)
    assert res.stats["n"] == 58 and res.stats["max"] <= 1e-12
    rep = r.meta["association"]
    assert (rep.n_dropped_ref, rep.n_dropped_est) == (2, 0)
    # position k with position k would have paired frames 11..59 with 12..59: not zero
    shifted = ape(ra[:58].replace(timestamps=np.arange(58.0)), rb.replace(timestamps=np.arange(58.0)))
    assert shifted.stats["max"] > 0.1


def test_kitti_frame_counts_and_mixed_pairs(tmp_path):
    rows = kitti_rows(30)
    a, c = tmp_path / "a.txt", tmp_path / "c.txt"
    a.write_text("\n".join(rows) + "\n")
    c.write_text("\n".join(rows[:25]) + "\n")
    with pytest.raises(AssociationError, match="equal pose counts"):
        associate_by_index(io.read(a, "kitti"), io.read(c, "kitti"))
    broken = list(rows)
    broken[5] = " ".join(["nan"] * 12)
    b = tmp_path / "b.txt"
    b.write_text("\n".join(broken) + "\n")
    kb = io.read(b, "kitti")
    tum = io.read(a, "kitti").replace(meta={})  # a side without frame numbers
    with pytest.raises(AssociationError, match="would shift every later pair"):
        associate_by_index(tum, kb)


def test_nanoseconds_from_seconds_inverts_seconds_from_int_to_the_nanosecond():
    ns = np.array([0, 1, 999_999_999, 1_700_000_000_123_456_789, -1_500_000_000], dtype=np.int64)
    t = seconds_from_int(ns, 10 ** 9)
    back = nanoseconds_from_seconds(t)
    assert back.dtype == np.int64
    # float64 seconds near 1.7e9 hold ~0.24 us; small times come back exactly
    np.testing.assert_array_equal(back[[0, 1, 2, 4]], ns[[0, 1, 2, 4]])
    assert abs(int(back[3]) - int(ns[3])) <= 256
