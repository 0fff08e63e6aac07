"""`report.html`: one self-contained page (no network) with the summary per variant, the
comparison of configurations, the runs and the figures. Every table sorts by a click on any
column heading and filters by the text typed above it, with a few lines of plain JavaScript in
the page; tables wider than the page scroll inside it rather than widening it."""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Sequence
from typing import Any

import pandas as pd

from runner.report.compare import COMPARED, FIGURES, fmt, spread

Cell = tuple[str, float | str | None]  # what is shown, and what it sorts by

_CSS = """
body { font-family: sans-serif; margin: 1.5em; color: #222; max-width: 100%; }
.scroll { overflow-x: auto; max-width: 100%; }
table.kanoa { border-collapse: collapse; font-size: 0.8em; }
table.kanoa th, table.kanoa td { border: 1px solid #ccc; padding: 0.15em 0.4em; }
table.kanoa td { text-align: right; white-space: nowrap; }
table.kanoa td.text { text-align: left; }
table.kanoa th { background: #eee; cursor: pointer; user-select: none; }
table.kanoa th[aria-sort="ascending"]::after { content: " \\25B2"; }
table.kanoa th[aria-sort="descending"]::after { content: " \\25BC"; }
table.kanoa tbody tr:nth-child(even) { background: #f7f7f7; }
input.filter { margin: 0.3em 0; padding: 0.2em; width: 20em; }
p.hint { color: #777; font-size: 0.8em; margin: 0; }
.better { color: #070; } .worse { color: #a00; }
figure { margin: 1.5em 0; } img { max-width: 100%; }
"""

# Sorting by a heading's column (numbers as numbers, blanks last) and filtering rows by text.
_SCRIPT = """
document.querySelectorAll("table.kanoa").forEach(function (table) {
  var body = table.tBodies[0];
  table.querySelectorAll("thead th[data-column]").forEach(function (th) {
    th.addEventListener("click", function () {
      var k = +th.dataset.column, up = th.getAttribute("aria-sort") !== "ascending";
      table.querySelectorAll("thead th").forEach(function (o) { o.removeAttribute("aria-sort"); });
      th.setAttribute("aria-sort", up ? "ascending" : "descending");
      var rows = Array.prototype.slice.call(body.rows);
      function key(row) {
        var c = row.cells[k], v = c.dataset.value !== undefined ? c.dataset.value : c.textContent;
        var n = parseFloat(v);
        return v === "" ? null : (isNaN(n) ? v.toLowerCase() : n);
      }
      rows.sort(function (a, b) {
        var x = key(a), y = key(b);
        if (x === null || y === null) { return x === y ? 0 : (x === null ? 1 : -1); }
        if (typeof x !== typeof y) { x = String(x); y = String(y); }
        return (x < y ? -1 : x > y ? 1 : 0) * (up ? 1 : -1);
      });
      rows.forEach(function (r) { body.appendChild(r); });
    });
  });
  var box = document.querySelector('input.filter[data-table="' + table.id + '"]');
  if (box) {
    box.addEventListener("input", function () {
      var words = box.value.toLowerCase().split(/\\s+/).filter(Boolean);
      Array.prototype.forEach.call(body.rows, function (row) {
        var text = row.textContent.toLowerCase();
        row.hidden = !words.every(function (w) { return text.indexOf(w) >= 0; });
      });
    });
  }
});
// A table wider than the page scrolls inside it, and says so.
document.querySelectorAll("div.scroll").forEach(function (box) {
  if (box.scrollWidth > box.clientWidth) {
    box.classList.add("wide");
    box.insertAdjacentHTML("beforebegin", '<p class="hint">scroll sideways for more columns</p>');
  }
});
// A view to share: report.html#sort=runs:wall s:desc&filter=runs:floor36 sorts the table
// "runs" by its heading "wall s", descending, and keeps its rows that contain "floor36".
(function () {
  var view = new URLSearchParams(location.hash.slice(1));
  view.getAll("sort").forEach(function (spec) {
    var p = spec.split(":");
    var heads = document.querySelectorAll("#" + p[0] + " thead th[data-column]");
    var th = Array.prototype.find.call(heads, function (h) { return h.textContent === p[1]; });
    if (th) {  // the first column of that heading
      th.click();
      if (p[2] === "desc") { th.click(); }
    }
  });
  view.getAll("filter").forEach(function (spec) {
    var k = spec.indexOf(":");
    var box = document.querySelector('input.filter[data-table="' + spec.slice(0, k) + '"]');
    if (box) { box.value = spec.slice(k + 1); box.dispatchEvent(new Event("input")); }
  });
})();
"""


def table_html(
    table_id: str,
    headings: Sequence[str],
    rows: Sequence[Sequence[Cell]],
    groups: Sequence[tuple[str, int]] = (),
) -> str:
    """A sortable, filterable table: `groups` (label, columns spanned) make a heading row
    above the column headings."""
    top = ""
    if groups:
        top = (
            "<tr>"
            + "".join(f'<th colspan="{n}">{html.escape(label)}</th>' for label, n in groups)
            + "</tr>"
        )
    heads = "".join(f'<th data-column="{k}">{html.escape(h)}</th>' for k, h in enumerate(headings))
    body = "\n".join("<tr>" + "".join(_td(c) for c in row) + "</tr>" for row in rows)
    return (
        f'<input class="filter" type="search" data-table="{table_id}" '
        f'placeholder="filter rows by text" aria-label="filter {table_id}">\n'
        f'<div class="scroll"><table class="kanoa" id="{table_id}"><thead>{top}'
        f"<tr>{heads}</tr></thead>\n<tbody>\n{body}\n</tbody></table></div>"
    )


def _td(cell: Cell) -> str:
    shown, value = cell
    if isinstance(value, str) or value is None:
        sort = "" if value is None else value
        return f'<td class="text" data-value="{html.escape(sort)}">{html.escape(shown)}</td>'
    sort = "" if math.isnan(value) else repr(value)
    return f'<td data-value="{sort}">{shown}</td>'  # shown is built here: no user text


def _number(value: Any) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        return math.nan
    return out


def summary_html(summarised: pd.DataFrame) -> str:
    headings = ["variant", "configuration", "runs"] + [h for _, h, _, _ in FIGURES]
    rows = []
    for _, r in summarised.iterrows():
        row: list[Cell] = [
            (str(r["variant"]), str(r["variant"])),
            (str(r["config"]), str(r["config"])),
            (str(r["runs"]), float(r["runs"])),
        ]
        for column, _, kind, _ in FIGURES:
            value = _number(r[column])
            text = spread(value, _number(r[f"{column}_min"]), _number(r[f"{column}_max"]), kind)
            row.append((html.escape(text), value))
        rows.append(row)
    return table_html("summary", headings, rows)


def comparison_html(compared: pd.DataFrame, configs: Sequence[str]) -> str:
    """Per compared figure one group of columns, one per configuration: its median, and for
    the others their ratio to the first configuration's, coloured by whether it is better."""
    kinds = {c: (h, kind, higher) for c, h, kind, higher in FIGURES}
    headings = ["variant"]
    groups: list[tuple[str, int]] = [("", 1)]
    for column in COMPARED:
        groups.append((kinds[column][0] + " (median)", len(configs)))
        headings += list(configs)
    rows = []
    for _, r in compared.iterrows():
        row: list[Cell] = [(html.escape(str(r["variant"])), str(r["variant"]))]
        for column in COMPARED:
            _, kind, higher = kinds[column]
            for k, config in enumerate(configs):
                value = _number(r[f"{config}: {column}"])
                text = html.escape(fmt(value, kind))
                ratio = _number(r.get(f"{config}: {column} ratio")) if k else math.nan
                if not math.isnan(ratio) and text:
                    # coloured where the ratio shown is not 1.00 and more is better or worse
                    # (a front of more points is neither: they may all be worse)
                    plain = higher is None or f"{ratio:.2f}" == "1.00"
                    better = None if plain else (ratio > 1) == higher
                    style = (
                        ""
                        if better is None
                        else (' class="better"' if better else ' class="worse"')
                    )
                    text += f" <span{style}>({ratio:.2f}x)</span>"
                row.append((text, value))
        rows.append(row)
    return table_html("comparison", headings, rows, groups)


def runs_html(table: pd.DataFrame, shown: Sequence[tuple[str, str, str]]) -> str:
    """The runs, one row each: the readable columns (those that have any value)."""
    labels = list(table["variant"].astype(str))
    present = [(c, h, k) for c, h, k in shown if c == "variant" or table[c].notna().any()]
    headings = [h for _, h, _ in present]
    rows = []
    for label, (_, r) in zip(labels, table.iterrows(), strict=True):
        row: list[Cell] = []
        for column, _, kind in present:
            value = r[column]
            if column == "variant":
                row.append((html.escape(label), label))
            elif isinstance(value, str):
                row.append((html.escape(value), value))
            else:
                number = _number(value) if value is not None and value is not pd.NA else math.nan
                text = fmt(number, kind or ("count" if column in _INTEGRAL else ""))
                row.append((text, number))
        rows.append(row)
    return table_html("runs", headings, rows)


_INTEGRAL = {
    "seed",
    "instances",
    "robots",
    "candidates",
    "feasible",
    "pareto_size",
    "states_max",
    "exact_points",
    "reference_points",
    "allocations",
}


def page(
    n_runs: int,
    skipped: Sequence[tuple[str, str]],
    sections: Sequence[tuple[str, str]],
    figures: Sequence[tuple[str, bytes]],
) -> str:
    """The whole page: the sections (heading, HTML) in order, then the figures."""
    images = "\n".join(
        f'<figure><img alt="{html.escape(title)}" '
        f'src="data:image/png;base64,{base64.b64encode(png).decode("ascii")}">'
        f"<figcaption>{html.escape(title)}</figcaption></figure>"
        for title, png in figures
    )
    if skipped:
        items = "".join(
            f"<li><code>{html.escape(path)}</code>: {html.escape(reason)}</li>"
            for path, reason in skipped
        )
        skipped_html = f"<ul>{items}</ul>"
    else:
        skipped_html = "<p>none</p>"
    body = "\n".join(f"<h2>{html.escape(h)}</h2>\n{content}" for h, content in sections)
    return f"""<!DOCTYPE html>
<html lang="en">
<head><meta charset="utf-8"><meta name="viewport" content="width=device-width">
<title>kanoa efficiency report</title><style>{_CSS}</style></head>
<body>
<h1>kanoa efficiency report</h1>
<p>{n_runs} runs read, {len(skipped)} skipped. Click a column's heading to sort by it; type in
the box above a table to keep the rows that contain every word. A view can be linked:
<code>report.html#sort=runs:wall s:desc&amp;filter=runs:floor36</code>.</p>
{body}
<h2>Figures</h2>
{images}
<h2>Skipped files</h2>
{skipped_html}
<script>{_SCRIPT}</script>
</body>
</html>
"""
