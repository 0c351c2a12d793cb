"""What a reader read, kept and refused: :class:`LoadReport`.

Every reader in :mod:`xrlab.io` returns ``(data, LoadReport)``. The report accounts for every
line of the file exactly once::

    lines_total == data_lines_kept + header + comment + blank + refused_total

``refused`` maps a reason to the number of lines dropped for it. The reasons used by the
readers are listed in :data:`REFUSE_REASONS`. Lines that were kept but changed or moved are
counted separately in ``repaired`` (they are part of ``data_lines_kept``, so they do not enter
the sum; kept oddities such as ``"repeated_timestamp_kept"`` too): ``"unsorted"`` (a row that came after a later timestamp and was moved by the stable
sort), ``"comma_decimal"`` (``1,5`` read as 1.5), ``"scientific_ns"`` (an integer nanosecond
stamp written as ``1.40363657975856E+018``), ``"ticks_disagree"`` (the two .NET tick columns of a
Unity raw log differ by more than the tolerance)...

For ROS bags a "line" is a message on the selected topic.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from xrlab.errors import XrlabError

__all__ = ["LoadReport", "REFUSE_REASONS", "REPAIR_REASONS", "RENORM_REPORT_THRESHOLD"]

#: a kept quaternion whose norm is off 1 by more than this is counted as renormalised
#: (``repaired["renormalised_quaternion"]``); every kept one is renormalised by the Trajectory
RENORM_REPORT_THRESHOLD = 1e-4

#: reasons for which a line is dropped (the keys of ``LoadReport.refused``)
REFUSE_REASONS = {
    "nan": "a field is NaN, inf or empty (row dropped)",
    "duplicate_timestamp": "same timestamp as an earlier row (the first one is kept)",
    "truncated_last_line": "the last line was cut short, e.g. by a logger killed mid-write (dropped)",
    "wrong_field_count": "a line with a different number of fields than the data",
    "unparseable_number": "a field that is not a number",
    "junk_after_data": "non-data lines after the last data line (e.g. spreadsheet residue)",
    "bad_quaternion": "a quaternion whose norm is 0 or far from 1",
    "bad_rotation": "a KITTI 3x3 block that is not a rotation (|R^T R - I| > 1e-2 or det <= 0)",
    "track_lost": "ORB-SLAM log row with TrackMode != 2 (kept in the DataFrame, not in the trajectory)",
    "no_stamp": "a bag message without a header stamp",
}

#: reasons for which a kept line was changed or moved (the keys of ``LoadReport.repaired``)
REPAIR_REASONS = {
    "unsorted": "row moved by the stable sort on time",
    "comma_decimal": "decimal commas read as points",
    "scientific_ns": "integer nanoseconds written in scientific notation (precision of the text)",
    "ticks_disagree": "the two .NET tick columns disagree by more than the tolerance",
    "renormalised_quaternion": f"quaternion norm off 1 by more than {RENORM_REPORT_THRESHOLD:g} (within "
                               "tolerance), renormalised",
    "float_formatted_int": "an integer field (nanoseconds, ticks) written with a decimal point, e.g. "
                           "1403636579758555000.0 (read exactly)",
    "unsorted_kept": "row earlier than a row above it, kept in file order (time_order='file', evo semantics)",
    "repeated_timestamp_kept": "same timestamp as an earlier row, kept (time_order='file', evo semantics)",
}


@dataclass
class LoadReport:
    """Accounting of one file read.

    Attributes
    ----------
    path : str
        The file.
    format : str
        Format name used to read it (``"tum"``, ``"euroc-imu"``...).
    lines_total : int
        Lines in the file (a last line without newline counts; a trailing newline does not
        add an empty line). Messages for a bag.
    data_lines_kept : int
        Lines that became samples of the returned data.
    header, comment, blank : int
        Column-name lines, ``#`` comment lines, empty (or separator-only) lines.
    refused : dict[str, int]
        Reason -> number of lines dropped (see :data:`REFUSE_REASONS`).
    repaired : dict[str, int]
        Reason -> number of kept lines that were changed or moved (see :data:`REPAIR_REASONS`).
    examples : dict[str, list[int]]
        Reason -> the first few 1-based line numbers concerned.
    notes : list[str]
        Free text: policies applied, choices made (e.g. which tick column is the time).
    """

    path: str
    format: str
    lines_total: int = 0
    data_lines_kept: int = 0
    header: int = 0
    comment: int = 0
    blank: int = 0
    refused: dict = field(default_factory=dict)
    repaired: dict = field(default_factory=dict)
    examples: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)

    MAX_EXAMPLES = 5

    # ------------------------------------------------------------ bookkeeping
    def refuse(self, reason, lines=(), count=None):
        """Count ``count`` (default ``len(lines)``) lines refused for ``reason``; keep examples."""
        lines = [int(x) for x in lines]
        n = len(lines) if count is None else int(count)
        if n <= 0:
            return
        self.refused[reason] = self.refused.get(reason, 0) + n
        self._example(reason, lines)

    def repair(self, reason, lines=(), count=None):
        """Count kept lines that were changed or moved for ``reason``."""
        lines = [int(x) for x in lines]
        n = len(lines) if count is None else int(count)
        if n <= 0:
            return
        self.repaired[reason] = self.repaired.get(reason, 0) + n
        self._example(reason, lines)

    def _example(self, reason, lines):
        ex = self.examples.setdefault(reason, [])
        room = self.MAX_EXAMPLES - len(ex)
        if room > 0:
            ex.extend(lines[:room])

    @property
    def refused_total(self):
        """Number of lines dropped, all reasons together."""
        return int(sum(self.refused.values()))

    @property
    def accounted(self):
        """``data_lines_kept + header + comment + blank + refused_total``."""
        return self.data_lines_kept + self.header + self.comment + self.blank + self.refused_total

    def check(self):
        """Raise :class:`~xrlab.errors.XrlabError` unless every line is counted exactly once.

        Returns
        -------
        LoadReport
            ``self``, so ``report.check()`` can be chained.
        """
        if self.accounted != self.lines_total:
            raise XrlabError(
                f"load report of {self.path} does not add up: {self.lines_total} lines but "
                f"{self.data_lines_kept} kept + {self.header} header + {self.comment} comment + "
                f"{self.blank} blank + {self.refused_total} refused = {self.accounted} (a reader bug)"
            )
        return self

    def as_dict(self):
        """A flat dict (one key per counter, ``refused_<reason>``, ``repaired_<reason>``) for tables."""
        d = dict(path=self.path, format=self.format, lines_total=self.lines_total,
                 data_lines_kept=self.data_lines_kept, header=self.header, comment=self.comment,
                 blank=self.blank, refused_total=self.refused_total)
        d.update({f"refused_{k}": v for k, v in sorted(self.refused.items())})
        d.update({f"repaired_{k}": v for k, v in sorted(self.repaired.items())})
        return d

    def _lines(self, reason):
        ex = self.examples.get(reason, [])
        if not ex:
            return ""
        more = ", ..." if (self.refused.get(reason, 0) or self.repaired.get(reason, 0)) > len(ex) else ""
        return f" (line{'s' if len(ex) > 1 else ''} {', '.join(map(str, ex))}{more})"

    def __str__(self):
        parts = [f"{self.data_lines_kept} kept"]
        for name in ("header", "comment", "blank"):
            v = getattr(self, name)
            if v:
                parts.append(f"{v} {name}")
        if self.refused_total:
            parts.append(f"{self.refused_total} refused")
        out = [f"{self.path} [{self.format}]: {self.lines_total} lines = " + " + ".join(parts)]
        for k, v in sorted(self.refused.items()):
            out.append(f"  refused {k}: {v}{self._lines(k)}")
        for k, v in sorted(self.repaired.items()):
            out.append(f"  repaired {k}: {v}{self._lines(k)}")
        for n in self.notes:
            out.append(f"  note: {n}")
        return "\n".join(out)
