"""The numbers the README prints, read back so that tests and benchmark checks compare the code
with the very digits a reader sees (not with a copy typed into the test).

A claim is held "to its printed digits": the measured value must round to what the README
prints, i.e. lie within half a unit of the last printed digit (:func:`printed_tolerance`).
"""

from __future__ import annotations

import re

from xrlab.config import checkout_root

__all__ = ["readme_text", "tables", "table_rows", "row_with", "numbers", "printed_tolerance", "assert_printed"]

_NUMBER = re.compile(r"[+\-\u2212]?\d(?:[\d,]*\d)?(?:\.\d+)?")  # "16,869" but not "1800," of "1800, 500"


def readme_text() -> str:
    """The checkout's README.md."""
    return (checkout_root() / "README.md").read_text(encoding="utf-8")


def tables(text: str) -> list[list[dict]]:
    """Every Markdown table in ``text``: a list of rows ``{column: cell}`` per table."""
    out, block = [], []
    for ln in [*text.splitlines(), ""]:
        if ln.startswith("|"):
            block.append(ln)
            continue
        if len(block) >= 3:
            cells = [[c.strip() for c in b.strip().strip("|").split("|")] for b in block]
            out.append([dict(zip(cells[0], r)) for r in cells[2:]])
        block = []
    return out


def table_rows(heading: str, text: str | None = None) -> list[dict]:
    """The rows of the first Markdown table in the ``## heading`` section of ``text`` (the README)."""
    text = readme_text() if text is None else text
    parts = re.split(r"^## (.*)$", text, flags=re.M)
    sections = dict(zip(parts[1::2], parts[2::2]))
    if heading not in sections:
        raise AssertionError(f"README.md has no section '## {heading}'")
    found = tables(sections[heading])
    if not found:
        raise AssertionError(f"README.md section '## {heading}' has no table")
    return found[0]


def row_with(heading: str, text: str, rows: list[dict] | None = None) -> dict:
    """The one row of :func:`table_rows` (or of ``rows``) whose first cell contains ``text``."""
    rows = [r for r in (table_rows(heading) if rows is None else rows) if text in next(iter(r.values()))]
    if len(rows) != 1:
        raise AssertionError(f"'## {heading}': {len(rows)} rows whose first cell contains {text!r}")
    return rows[0]


def numbers(text: str) -> list[str]:
    """The numbers in ``text`` as printed (``"16,869"``, ``"+264.9"``, ``"−3.0"``), in order."""
    return _NUMBER.findall(text)


def _value(token: str) -> float:
    return float(token.replace(",", "").replace("\u2212", "-"))


def printed_tolerance(token: str) -> float:
    """Half a unit of the last printed digit of ``token`` (``"86.63"`` -> 0.005; ``"16,869"`` -> 0.5)."""
    decimals = len(token.split(".")[1]) if "." in token else 0
    return 0.5 * 10.0 ** -decimals


def assert_printed(measured: float, token: str, what: str, *, exact: bool = False) -> None:
    """Fail unless ``measured`` rounds to the README's ``token`` (``exact``: equal, for counts).

    A relative 1e-9 of slack keeps a value that sits on a rounding boundary from failing on
    floating-point noise alone.
    """
    want = _value(token)
    if exact:
        assert measured == want, f"README prints {what} {token}; the code gives {measured}"
        return
    tol = printed_tolerance(token) * (1 + 1e-9)
    decimals = len(token.split(".")[1]) if "." in token else 0
    assert abs(measured - want) <= tol, (
        f"README prints {what} {token}; the code gives {measured:.{decimals + 3}f} "
        f"(prints as {measured:.{decimals}f}): correct the README or the code")
