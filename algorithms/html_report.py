"""Small, self-contained HTML pages for the Processing results viewer (tables, an optional
plotly chart), written atomically so that a failed run leaves no half-written file."""
import html
import os
import uuid
import warnings

STYLE = """
body { font-family: sans-serif; margin: 1.5em; color: #111; }
h1 { font-size: 1.3em; } h2 { font-size: 1.1em; margin-top: 1.5em; }
table { border-collapse: collapse; margin: 0.5em 0 1em 0; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }
th { background: #eee; } td.label, th.label { text-align: left; }
tr.total td { font-weight: bold; border-top: 2px solid #444; }
p.note { color: #444; max-width: 50em; }
"""


def escape(value):
    return html.escape(str(value))


def table(headers, rows, total_rows=()):
    """An HTML table; the first column is a label (left-aligned).  Cells are text already
    formatted; rows whose index is in total_rows are set in bold."""
    out = ["<table>", "<tr>"]
    out += ['<th class="label">{0}</th>'.format(escape(headers[0]))]
    out += ["<th>{0}</th>".format(escape(h)) for h in headers[1:]]
    out.append("</tr>")
    for i, row in enumerate(rows):
        out.append('<tr class="total">' if i in total_rows else "<tr>")
        out.append('<td class="label">{0}</td>'.format(escape(row[0])))
        out += ["<td>{0}</td>".format(escape(cell)) for cell in row[1:]]
        out.append("</tr>")
    out.append("</table>")
    return "\n".join(out)


def plotly_modules():
    """(plotly.graph_objects, plotly.io, plotly.subplots), or None when plotly is missing."""
    try:
        with warnings.catch_warnings():
            # importing plotly warns from inside the library (as QGIS's own plots note)
            warnings.filterwarnings("ignore", category=ResourceWarning)
            warnings.filterwarnings("ignore", category=ImportWarning)
            warnings.filterwarnings("ignore", category=DeprecationWarning)
            import plotly.graph_objects as go
            import plotly.io as pio
            import plotly.subplots as subplots
    except ImportError:
        return None
    return go, pio, subplots


def figure_html(figure, pio):
    """A plotly figure as an HTML fragment with plotly.js inside (works offline)."""
    return pio.to_html(figure, include_plotlyjs=True, full_html=False)


def page(title, parts):
    return ("<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{0}</title>"
            "<style>{1}</style></head><body>\n<h1>{0}</h1>\n{2}\n</body></html>\n").format(
                escape(title), STYLE, "\n".join(parts))


def write(path, text):
    """Write ``text`` to ``path`` through a temporary file beside it, then rename it there."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    temporary = os.path.join(folder, ".{0}.{1}.part".format(os.path.basename(path),
                                                            uuid.uuid4().hex[:8]))
    try:
        with open(temporary, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(temporary, path)
    except BaseException:
        if os.path.exists(temporary):
            os.remove(temporary)
        raise
