"""Write report pages into one PDF with matplotlib's PDF backend (no LaTeX needed).

Text is embedded as TrueType (``pdf.fonttype = 42``), so the PDF's text layer holds the section
titles, the numbers and the exact ``P``: it can be searched, copied and tested. The PDF carries
no creation date unless ``SOURCE_DATE_EPOCH`` is set (then that date), so rerunning the same
report gives the same bytes.
"""

from __future__ import annotations

import datetime as _dt
import os
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import matplotlib
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure

from .style import plain_text

__all__ = ["PDF_RC", "pdf_metadata", "write_pdf"]

PDF_RC: Mapping[str, Any] = {
    "pdf.fonttype": 42,
    "pdf.compression": 6,
    "font.size": 9.0,
    "axes.titlesize": 10.0,
    "axes.labelsize": 9.0,
    "legend.fontsize": 8.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "mathtext.fontset": "dejavusans",
}
"""rcParams used while pages are drawn and saved (TrueType text, fonts >= 8 pt)."""


def pdf_metadata(title: str, subject: str, keywords: str) -> dict[str, Any]:
    """PDF document information: fixed fields, ``CreationDate`` only from SOURCE_DATE_EPOCH."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    created: _dt.datetime | None = None
    if epoch is not None and epoch.strip().isdigit():
        created = _dt.datetime.fromtimestamp(int(epoch), tz=_dt.UTC)
    return {
        "Title": title,
        "Subject": subject,
        "Keywords": keywords,
        "Creator": "mrac-analysis report",
        "CreationDate": created,
    }


def write_pdf(
    path: Path,
    pages: Iterable[tuple[str, Callable[[], Figure]]],
    *,
    metadata: Mapping[str, Any],
    footer: str = "",
    on_page: Callable[[str], None] | None = None,
) -> list[str]:
    """Draw each page and append it to the PDF at ``path``.

    Parameters
    ----------
    path : Path
        Output file (written directly: the caller provides a temporary location).
    pages : iterable of (str, callable)
        ``(title, make_figure)``; figures are made one at a time, saved and released, so a
        long report never holds every page in memory.
    metadata : mapping
        PDF document information (see :func:`pdf_metadata`).
    footer : str
        Text printed at the bottom of every page, followed by ``page k``.
    on_page : callable, optional
        Called with each page title after it is written (progress).

    Returns
    -------
    list of str
        The page titles, in order.
    """
    titles: list[str] = []
    rc: Any = dict(PDF_RC)
    with matplotlib.rc_context(rc), PdfPages(path, metadata=dict(metadata)) as pdf:
        for number, (title, make) in enumerate(pages, start=1):
            figure = make()
            figure.text(
                0.5,
                0.012,
                plain_text(f"{footer}  ·  page {number}" if footer else f"page {number}"),
                ha="center",
                va="bottom",
                fontsize=8,
                color="0.4",
            )
            pdf.savefig(figure)
            figure.clear()
            titles.append(title)
            if on_page is not None:
                on_page(title)
    return titles
