"""The self-contained HTML report of `amoebot demo` (images embedded, opens offline)."""

from __future__ import annotations

import base64
import html
import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from amoebot.shared.fileio import atomic_write_text, jsonable


def _img(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(path.name)}" src="data:image/png;base64,{data}">'


def table(headers: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in headers)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(_fmt(v))}</td>" for v in row) + "</tr>"
        for row in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


class Report:
    """Sections of text, tables and PNG figures, written as one HTML file."""

    def __init__(self, title: str) -> None:
        self.title = title
        self.parts: list[str] = []

    def section(self, title: str, text: str = "") -> None:
        self.parts.append(f"<h2>{html.escape(title)}</h2>")
        if text:
            self.parts.append(f"<p>{html.escape(text)}</p>")

    def paragraph(self, text: str) -> None:
        self.parts.append(f"<p>{html.escape(text)}</p>")

    def raw(self, fragment: str) -> None:
        self.parts.append(fragment)

    def figures(self, paths: Iterable[Path], caption: str = "") -> None:
        imgs = [_img(p) for p in paths if p.exists() and p.suffix.lower() == ".png"]
        if imgs:
            cap = f"<figcaption>{html.escape(caption)}</figcaption>" if caption else ""
            self.parts.append(f"<figure>{''.join(imgs)}{cap}</figure>")

    def write(self, path: Path, summary: dict[str, Any]) -> Path:
        css = (
            "body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}"
            "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;"
            "padding:3px 8px;text-align:right}th{background:#eee}img{max-width:100%;"
            "margin:4px;border:1px solid #ddd}figure{margin:1em 0}pre{background:#f6f6f6;"
            "padding:1em;overflow-x:auto;font-size:80%}"
        )
        doc = (
            f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(self.title)}"
            f"</title><style>{css}</style></head><body><h1>{html.escape(self.title)}</h1>"
            + "".join(self.parts)
            + "<h2>Summary (JSON)</h2><pre>"
            + html.escape(json.dumps(jsonable(summary), indent=2))
            + "</pre></body></html>"
        )
        return atomic_write_text(path, doc)
