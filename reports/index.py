"""The report's front page, index.html and index.md: every figure and table, what each reproduces, where the
numbers come from, and what is not built with the command that builds it. Links go only to files the report
wrote (tests/test_report_links.py walks the committed indexes)."""

from __future__ import annotations

import html
import os
import re
import unicodedata
from pathlib import Path

from .build import Report, code_html

CSS = """
body{font-family:system-ui,sans-serif;max-width:1180px;margin:1.5em auto;padding:0 1em;color:#222;line-height:1.4}
h1{font-size:1.5em}h2{font-size:1.2em;margin-top:2em;border-bottom:1px solid #ddd;padding-bottom:.2em}h3{font-size:1.05em}
table.tbl{border-collapse:collapse;font-size:12.5px;margin:.5em 0 1em}table.tbl caption{text-align:left;font-weight:600;padding:.2em 0}
table.tbl th,table.tbl td{border:1px solid #ccc;padding:3px 6px;text-align:right;white-space:nowrap}
table.tbl th{background:#f3f3f3;white-space:normal;text-align:center}table.tbl td:first-child{text-align:left}
table.prov td{padding:2px 10px 2px 0;vertical-align:top}table.prov td:first-child{color:#555;white-space:nowrap}
figure{margin:1em 0}figure img{max-width:100%;border:1px solid #eee}figcaption{font-size:13px;color:#444}
.missing{color:#a33}.note{font-size:12px;color:#555}b.yes{color:#070}b.no{color:#b00}b.other{color:#a60}
div.row2{display:flex;gap:1%}div.row2 figure{width:49.5%;margin:.3em 0}.top{border:1px solid #d9a;padding:.5em;background:#fdf3f3}
small{color:#666}li{margin:.2em 0}.paper{color:#777}blockquote{color:#444;border-left:3px solid #ccc;margin:.6em 0;padding-left:.8em}
table.tbl td small{font-size:11px}code{background:#f4f4f4;padding:0 .2em}
div.clips{display:flex;flex-wrap:wrap;gap:1%}div.clips figure{width:24%;margin:.3em 0}div.clips img,div.clips video{width:100%}
"""


def _rel(p: Path, out: Path) -> str:
    return os.path.relpath(p, out).replace(os.sep, "/")


def anchor(title: str) -> str:
    """The id GitHub gives a Markdown heading: lower case; letters, marks, digits, connector punctuation
    (``_``), spaces and hyphens kept, everything else dropped; each space a hyphen."""
    keep = "".join(ch for ch in title.lower()
                   if ch in " -" or unicodedata.category(ch)[0] in "LMN" or unicodedata.category(ch) == "Pc")
    return keep.replace(" ", "-")


class Anchors:
    """Unique heading ids in page order, as GitHub makes them (a repeated heading gets -1, -2, ...)."""

    def __init__(self):
        self.seen: dict[str, int] = {}

    def __call__(self, title: str) -> str:
        a = anchor(title)
        n = self.seen.get(a, 0)
        self.seen[a] = n + 1
        return a if n == 0 else f"{a}-{n}"


def _headings(markdown: str) -> list[str]:
    return [line.lstrip("#").strip() for line in markdown.splitlines() if re.match(r"^#{1,6} ", line)]


def write(report: Report) -> tuple[Path, Path]:
    out = report.out
    intro = ("Reproduces the figures and tables of *Efficient hindsight reinforcement learning using demonstrations for "
             "robotic tasks with sparse rewards* from the runs of one profile.")
    md = ["# caher reproduction report", ""]
    profile = html.escape(str(report.provenance.get("profile")))
    h = [f"<!doctype html><html><head><meta charset='utf-8'><title>caher report: {profile}</title>"
         f"<style>{CSS}</style></head><body>", "<h1>caher reproduction report</h1>"]
    for n in report.notes[:1] if report.notes and report.notes[0].startswith("These runs learn nothing") else []:
        md += [f"**{n}**", ""]
        h.append(f"<p class='top'><b>{code_html(n)}</b></p>")
    notes = [n for n in report.notes if not n.startswith("These runs learn nothing")]
    md += [intro, ""]
    h.append("<p>" + re.sub(r"\*([^*]+)\*", r"<i>\1</i>", intro) + "</p>")
    if report.bottom:
        md += ["## Bottom line", ""] + [f"- {b}" for b in report.bottom] + [""]
        h.append("<h2>Bottom line</h2><ul class='bottom'>" + "".join(f"<li>{code_html(b)}</li>" for b in report.bottom)
                 + "</ul>")
    md += ["## Provenance", ""]
    md += [f"- {k}: {v}" for k, v in report.provenance.items()]
    h.append("<h2>Provenance</h2><table class='prov'>")
    h += [f"<tr><td>{html.escape(k)}</td><td>{code_html(v)}</td></tr>" for k, v in report.provenance.items()]
    h.append("</table>")
    for n in notes:
        md += ["", f"*{n}*"]
        h.append(f"<p class='note'>{code_html(n)}</p>")

    # Heading ids in the order the page has them (the headings above, then the contents, then each entry's).
    ids = Anchors()
    for t in ("caher reproduction report", *(["Bottom line"] if report.bottom else []), "Provenance", "Contents"):
        ids(t)
    absent = [e for e in report.entries if e.missing]
    if absent:
        ids("Not built")
    entry_ids = []
    for e in report.entries:
        entry_ids.append(ids(e.title))
        if not e.missing and e.markdown:
            for sub in _headings(_body(e.markdown)):
                ids(sub)

    md += ["", "## Contents", ""]
    h.append("<h2>Contents</h2><ul>")
    for i, e in enumerate(report.entries):
        state = " — not built" if e.missing else ""
        md.append(f"- [{e.title}](#{entry_ids[i]}): {e.reproduces}{state}")
        h.append(f"<li><a href='#e{i}'>{html.escape(e.title)}</a>: {html.escape(e.reproduces)}"
                 + (" <span class='missing'>— not built</span>" if e.missing else "") + "</li>")
    h.append("</ul>")
    if absent:
        md += ["", "## Not built", "", "Each with the command that builds it:", ""]
        md += [f"- {e.title}: {e.missing}" for e in absent]
        h.append("<h2>Not built</h2><p>Each with the command that builds it:</p><ul>"
                 + "".join(f"<li>{html.escape(e.title)}: {code_html(e.missing)}</li>" for e in absent) + "</ul>")
    clips_at, clips_md, clips_h = _clips(report)
    for i, e in enumerate(report.entries):
        if i == clips_at:
            md += clips_md
            h += clips_h
        h.append(f"<h2 id='e{i}'>{html.escape(e.title)}</h2><p>Reproduces: {html.escape(e.reproduces)}</p>")
        md += ["", f"## {e.title}", "", f"Reproduces: {e.reproduces}", ""]
        if e.missing:
            h.append(f"<p class='missing'>Not built: {code_html(e.missing)}</p>")
            md.append(f"Not built: {e.missing}")
            continue
        if e.note:
            h.append(f"<p class='missing'>{code_html(e.note)}</p>")
            md += [f"*{e.note}*", ""]
        files = [p for p in e.files if p.exists()]
        links = " · ".join(f"<a href='{_rel(p, out)}'>{p.suffix[1:]}: {_rel(p, out)}</a>" for p in files)
        if e.kind in ("table", "claims"):
            h.append(e.html or "")
            if e.markdown:
                md.append(_body(e.markdown))
        else:
            pngs = [p for p in files if p.suffix == ".png"]
            cells = [f"<figure><img src='{_rel(p, out)}' alt='{html.escape(p.stem)}'><figcaption>{html.escape(p.name)}"
                     f"{' (against env steps)' if p.stem.endswith('_steps') else ''}</figcaption></figure>" for p in pngs]
            h.append(f"<div class='row{len(pngs)}'>{''.join(cells)}</div>")
            md += [f"![{p.stem}]({_rel(p, out)})" for p in pngs]
        h.append(f"<p class='note'>Files: {links}</p>")
        md.append("")
        md.append("Files: " + ", ".join(f"[{_rel(p, out)}]({_rel(p, out)})" for p in files))
    if clips_at == len(report.entries):
        md += clips_md
        h += clips_h
    h.append("</body></html>")
    (out / "index.md").write_text("\n".join(md) + "\n")
    (out / "index.html").write_text("\n".join(h) + "\n")
    return out / "index.html", out / "index.md"


def _body(markdown: str) -> str:
    """A table's or the claims' Markdown without its own heading and "Reproduces" line."""
    return markdown.split("\n", 3)[-1].strip()


# ---- clips of the policy (reports.render), after the last of Figures 14-15's entries -------------------------

CLIPS_TITLE = "Clips of the policy per λ"
CLIP_FACTS = (("seed", "seed"), ("eval_seed", "eval seed"), ("success", "success"))  # clips.json key, caption word


def _num(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _clips(report: Report) -> tuple[int, list[str], list[str]]:
    """(where the clips block goes: the index of the entry it precedes, its Markdown lines, its HTML parts). Shows
    every clip in ``<out>/clips/``; without clips, where the λ grid's figures are built, one line with the command
    that renders them, or why this machine cannot."""
    from . import render
    from .build import shown_path

    lam = [i for i, e in enumerate(report.entries) if e.kind == "figure" and "per λ" in e.title]
    if not lam:
        return -1, [], []
    at, out = lam[-1] + 1, report.out
    found = render.clips_in(out)
    built = any(not report.entries[i].missing for i in lam)
    if not found and not built:
        return -1, [], []
    profile = str(report.provenance.get("profile") or "PROFILE")
    default_out = Path(f"reports/out/{profile}")
    where = "" if out.resolve() == default_out.resolve() else f" --out {shown_path(out)}"
    cmd = f"caher-report clips --profile {profile}{where}"
    md, h = ["", f"### {CLIPS_TITLE}", ""], [f"<h3>{CLIPS_TITLE}</h3>"]
    if not found:
        why = render.unavailable()
        line = (f"No clips: {why}; then `{cmd}`." if why else
                f"No clips: `{cmd}` renders one evaluation episode per λ (seed 0's runs, one eval seed) into clips/.")
        return at, md + [line, ""], [f"<p class='note'>{code_html(line)}</p>"]
    seeds = sorted({str(i.get("eval_seed")) for _, _, i in found if i.get("eval_seed") is not None})
    line = (f"One deterministic evaluation episode per λ, rendered by MuJoCo from each run's policy.pt "
            f"({'eval seed ' + ', '.join(seeds) if seeds else 'eval seed unknown'}); `{cmd}` renders them again.")
    md += [line, ""]
    cells = []
    for lam_v, p, i in found:
        caption = ", ".join([f"λ = {lam_v}"] + [f"{name} {_num(i[k])}" for k, name in CLIP_FACTS
                                                 if isinstance(i.get(k), (int, float))])
        src = _rel(p, out)
        if p.suffix.lower() == ".gif":
            md.append(f"![{caption}]({src})")
            media = f"<img src='{src}' alt='{html.escape(caption)}'>"
        else:
            md.append(f"[{caption} ({p.name})]({src})")
            media = f"<video src='{src}' controls loop muted></video>"
        cells.append(f"<figure>{media}<figcaption>{html.escape(caption)}</figcaption></figure>")
    h += [f"<p class='note'>{code_html(line)}</p>", f"<div class='clips'>{''.join(cells)}</div>"]
    return at, md + [""], h
