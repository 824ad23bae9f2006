"""`planquad report LOG... -o report.html`: one self-contained page that opens offline.

The summary table of every log, the paper's figures (build_figures, as PNGs inlined as
data URIs), the video if one is given (inlined too), each log's scenario text and its
warnings. Nothing is fetched: no scripts, no fonts, no links out. Text from a log is
untrusted and escaped.
"""

from __future__ import annotations

import base64
import html
import io
import os
import pathlib
from collections.abc import Sequence

from planquad.errors import OutputError
from planquad.files import written_atomically
from planquad.viz.labels import drawing

MAX_VIDEO_BYTES = 64 << 20     # inlined as base64: a page of at most ~90 MB
STYLE = """body{font:15px/1.45 system-ui,sans-serif;margin:2em auto;max-width:1200px;color:#222}
table{border-collapse:collapse;margin:1em 0}th,td{padding:.3em .8em;border-bottom:1px solid #ddd;text-align:right}
th:first-child,td:first-child{text-align:left}img,video{max-width:100%;border:1px solid #ddd;margin:.5em 0}
pre{background:#f6f6f6;padding:1em;overflow-x:auto}.warn{color:#a40}"""


def _png(fig) -> str:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    return base64.b64encode(buffer.getvalue()).decode("ascii")


def _video_bytes(path: pathlib.Path) -> bytes:
    """The video to inline: a regular file of at most MAX_VIDEO_BYTES, its size checked before
    it is read (a FIFO, a device or a huge file is refused without reading it)."""
    from planquad.errors import ScenarioError
    from planquad.files import read_regular_file

    try:
        return read_regular_file(path, MAX_VIDEO_BYTES, what="video to inline")
    except ScenarioError as error:
        raise OutputError(str(error)) from None
    except OSError as error:
        raise OutputError(f"{path}: cannot read the video ({error.strerror or error})") from None


def _row(p) -> str:
    s = p.log.summary or {}
    e = s.get("error") if isinstance(s.get("error"), dict) else {}     # a log's summary is untrusted
    cells = [p.label, s.get("outcome", "cut short (no summary)"), f"{len(p.log.steps)}",
             *(f"{float(e[k]):.4g}" if isinstance(e.get(k), (int, float)) else "–"
               for k in ("max_position_error", "rms_position_error")),
             f"{e.get('saturated_steps', '–')}"]
    return "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in cells) + "</tr>"


def _scenario_text(data: bytes) -> str:
    """The log's scenario as a <pre> block; one larger than any scenario planquad reads (1 MiB)
    is named, not inlined: a forged log's 200 MB attachment made a 1 GB page (escaped) and took
    3.6 GB of memory to write it."""
    from planquad.scenario.yaml_lines import MAX_BYTES

    if len(data) > MAX_BYTES:
        return (f"<p class='warn'>its scenario.yaml attachment is {len(data)} bytes, larger than any scenario "
                f"planquad reads ({MAX_BYTES} bytes): not shown</p>")
    return f"<pre>{html.escape(data.decode('utf-8', errors='replace'))}</pre>"


def _warnings(summary) -> list:
    """The summary's warnings as a list whatever a forged log holds there (a number, a text, a
    mapping): each shown as text, escaped."""
    warnings = (summary or {}).get("warnings", ())
    return list(warnings) if isinstance(warnings, (list, tuple)) else [] if warnings is None else [warnings]


def build_report(log_paths: Sequence[str | os.PathLike], *, labels: Sequence[str] | None = None,
                 video: str | os.PathLike | None = None, title: str | None = None) -> str:
    """The page's HTML text for these logs (and a video file to inline)."""
    from planquad.viz.figures import FIGURES, build_figures, load_logs

    logs = load_logs(log_paths, labels=labels)
    inlined = None if video is None else _video_bytes(pathlib.Path(video))   # refused before any drawing
    with drawing():
        figures = {name: _png(fig) for name, fig in build_figures(logs).items()}
    title = title or "planquad report: " + ", ".join(p.label for p in logs)
    parts = [f"<!doctype html><html lang='en'><head><meta charset='utf-8'><title>{html.escape(title)}</title>",
             f"<style>{STYLE}</style></head><body><h1>{html.escape(title)}</h1>",
             "<h2>Summary</h2><table><tr><th>run</th><th>outcome</th><th>steps</th><th>max |e_p| [m]</th>"
             "<th>RMS |e_p| [m]</th><th>saturated steps</th></tr>", *map(_row, logs), "</table>"]
    for p in logs:
        for warning in _warnings(p.log.summary):
            parts.append(f"<p class='warn'>{html.escape(p.label)}: {html.escape(str(warning))}</p>")
    if video is not None:
        data = inlined
        kind = "video/mp4" if str(video).lower().endswith(".mp4") else "image/gif"
        encoded = base64.b64encode(data).decode("ascii")
        parts.append("<h2>Video</h2>" + (f"<video id='video' controls muted src='data:{kind};base64,{encoded}'></video>"
                                         if kind == "video/mp4" else
                                         f"<img id='video' alt='video' src='data:{kind};base64,{encoded}'>"))
    parts.append("<h2>Figures</h2>")
    for name, png in figures.items():
        parts.append(f"<figure><img alt='{name}' src='data:image/png;base64,{png}'>"
                     f"<figcaption>{html.escape(FIGURES[name])}</figcaption></figure>")
    parts.append("<h2>Scenarios</h2>")
    for p in logs:
        parts.append(f"<h3>{html.escape(p.label)}</h3>{_scenario_text(p.log.attachments.get('scenario.yaml', b''))}")
    parts.append("</body></html>")
    return "\n".join(parts)


def write_report(log_paths, out_path, *, labels=None, video=None, force: bool = False) -> pathlib.Path:
    """build_report written to out_path (atomically; an existing file only with force)."""
    out = pathlib.Path(out_path)
    if out.suffix.lower() not in (".html", ".htm"):
        raise OutputError(f"{out}: expected a page name ending in .html")
    if out.exists() and not force:
        raise OutputError(f"{out}: exists; pass --force to overwrite it")
    if not out.parent.is_dir():
        raise OutputError(f"{out}: folder {out.parent} does not exist; create it first")
    page = build_report(log_paths, labels=labels, video=video)
    with written_atomically(out) as partial:
        pathlib.Path(partial).write_text(page, encoding="utf-8")
    return out
