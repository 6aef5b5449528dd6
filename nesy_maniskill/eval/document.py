"""A tiny document written both as Markdown and as self-contained HTML (the report's)."""

from __future__ import annotations

import html
from collections.abc import Sequence
from typing import Any


class Document:
    """A tiny document written both as Markdown and as self-contained HTML."""

    def __init__(self) -> None:
        self.blocks: list[tuple[str, Any]] = []

    def heading(self, level: int, text: str) -> None:
        self.blocks.append(("h", (level, text)))

    def para(self, text: str) -> None:
        self.blocks.append(("p", text))

    def table(self, header: Sequence[str], body: Sequence[Sequence[str]]) -> None:
        self.blocks.append(("table", (list(header), [list(r) for r in body])))

    def image(self, rel_path: str, caption: str) -> None:
        self.blocks.append(("img", (rel_path, caption)))

    def markdown(self) -> str:
        out = []
        for kind, data in self.blocks:
            if kind == "h":
                out.append("#" * data[0] + " " + data[1])
            elif kind == "p":
                out.append(data)
            elif kind == "table":
                header, body = data
                esc = [[str(x).replace("|", "\\|") for x in row] for row in [header, *body]]
                out.append("\n".join(
                    ["| " + " | ".join(esc[0]) + " |", "|" + "---|" * len(header)]
                    + ["| " + " | ".join(r) + " |" for r in esc[1:]]
                ))
            else:
                out.append(f"![{data[1]}]({data[0]})\n\n*{data[1]}*")
        return "\n\n".join(out) + "\n"

    def html(self, title: str) -> str:
        e = html.escape
        parts = []
        for kind, data in self.blocks:
            if kind == "h":
                parts.append(f"<h{data[0]}>{e(data[1])}</h{data[0]}>")
            elif kind == "p":
                parts.append(f"<p>{e(data)}</p>")
            elif kind == "table":
                header, body = data
                rows = "".join("<tr>" + "".join(f"<td>{e(str(x))}</td>" for x in r) + "</tr>" for r in body)
                parts.append("<table><thead><tr>" + "".join(f"<th>{e(h)}</th>" for h in header)
                             + f"</tr></thead><tbody>{rows}</tbody></table>")
            else:
                parts.append(f'<figure><img src="{e(data[0])}" alt="{e(data[1])}">'
                             f"<figcaption>{e(data[1])}</figcaption></figure>")
        style = ("body{font-family:sans-serif;max-width:1200px;margin:2em auto;padding:0 1em}"
                 "table{border-collapse:collapse;margin:1em 0;font-size:90%}"
                 "td,th{border:1px solid #ccc;padding:3px 8px;text-align:left}th{background:#eee}"
                 "img{max-width:100%}figcaption{font-style:italic;font-size:90%}")
        return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{e(title)}</title>"
                f"<style>{style}</style></head><body>\n" + "\n".join(parts) + "\n</body></html>\n")

