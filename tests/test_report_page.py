"""The report read top down: its bottom line first, tables that fit the page, a clean provenance for a report
of committed code, and hints that work where the reader stands."""

import os
import shutil
import subprocess
from pathlib import Path

import pandas as pd
import pytest

from reports import build, synthetic, tables
from reports.stats import StatsConfig

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    recs = synthetic.records(seeds=(0, 1, 2, 3, 4), epochs=6, only={"table1", "table2"}, profile="verdicts")
    out = tmp_path_factory.mktemp("report")
    r = build.build(synthetic.frame(recs), {"profile": "verdicts", "source": "synthetic"}, out, StatsConfig(),
                    formats=("png",))
    from reports import index

    index.write(r)
    return r, out


@pytest.mark.fast
def test_the_report_opens_with_its_bottom_line(report):
    r, out = report
    md = (out / "index.md").read_text()
    first = next(line for line in md.splitlines() if line.startswith("## "))
    assert first == "## Bottom line"
    assert r.bottom[0].startswith("The paper's claims: ") and " yes, " in r.bottom[0]
    assert any(b.startswith("Table 1 (high-quality demos)") and "(paper 1.00)" in b for b in r.bottom)
    assert r.bottom[-1].startswith("Budget: ")
    html = (out / "index.html").read_text()
    assert html.index("<h2>Bottom line</h2>") < html.index("<h2>Provenance</h2>")


@pytest.mark.fast
def test_a_tables_html_is_one_table_per_column_group():
    shown = pd.DataFrame({"Method": ["a", "b"], "Push: best": ["1", "2"], "Push: final": ["3", "4"],
                          "Pick-and-place: best": ["5", "6"]})
    t = tables.Table("t", "T", "r", pd.DataFrame(), shown)
    html = t.html()
    assert html.count("<table") == 2 and html.count("<th>Method</th>") == 2
    assert "<caption>Push</caption>" in html and "<caption>Pick-and-place</caption>" in html


@pytest.mark.fast
def test_hints_name_the_command_that_works_where_the_reader_stands(tmp_path, monkeypatch):
    c = tables.Context(StatsConfig(), "quick")
    monkeypatch.chdir(ROOT)
    assert c.make("table1") == "make reproduce-table1 PROFILE=quick"
    monkeypatch.chdir(tmp_path)  # no Makefile: caher-sweep itself
    assert c.make("table1") == "caher-sweep table1 profile=quick"


@pytest.mark.fast
def test_provenance_counts_only_the_codes_dirt(tmp_path):
    """A results folder or the README rewritten by the report does not make it "dirty"; the code does."""
    repo = tmp_path / "repo"
    for p in ("reports/results/x.md", "reports/stats.py", "README.md"):
        (repo / p).parent.mkdir(parents=True, exist_ok=True)
        (repo / p).write_text("a\n")
    git = ["git", "-c", "user.email=t@t", "-c", "user.name=t"]
    subprocess.run(git + ["init", "-q"], cwd=repo, check=True)
    subprocess.run(git + ["add", "."], cwd=repo, check=True)
    subprocess.run(git + ["commit", "-qm", "x"], cwd=repo, check=True)

    def dirty():
        out = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", *build.CODE_PATHS],
                             cwd=repo, capture_output=True, text=True, check=True)
        return bool(out.stdout.strip())

    (repo / "reports/results/x.md").write_text("b\n")
    (repo / "README.md").write_text("b\n")
    assert not dirty()
    (repo / "reports/stats.py").write_text("b\n")
    assert dirty()


def chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.skipif(chromium() is None, reason="no headless Chromium (apt-get install chromium)")
def test_the_committed_report_fits_a_1280_px_page(tmp_path):
    """Headless Chromium at a 1280 px viewport: the bottom line comes first, and no table is wider than its
    box or than the page's text column."""
    src = ROOT / "reports" / "results" / "verdicts"
    page = tmp_path / "index.html"
    probe = ("<script>window.onload=function(){var r=[];document.querySelectorAll('table').forEach(function(t){"
             "r.push([t.scrollWidth,t.clientWidth,Math.round(t.getBoundingClientRect().right),"
             "Math.round(document.body.getBoundingClientRect().right)].join(','))});"
             "var h=document.querySelector('h2');var p=document.createElement('pre');p.id='probe';"
             "p.textContent=(h?h.textContent:'')+'|'+r.join(';');document.body.appendChild(p)}</script>")
    page.write_text((src / "index.html").read_text().replace("</body>", probe + "</body>"))
    for f in src.glob("*.png"):
        os.symlink(f, tmp_path / f.name)
    out = subprocess.run([chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--window-size=1280,2000",
                          "--virtual-time-budget=5000", "--dump-dom", page.as_uri()],
                         capture_output=True, text=True, timeout=120).stdout
    probe_text = out.split("<pre id=\"probe\">", 1)[1].split("</pre>", 1)[0]
    first, widths = probe_text.split("|", 1)
    assert first == "Bottom line"
    rows = [list(map(int, w.split(","))) for w in widths.split(";") if w]
    assert rows
    for scroll, client, right, body in rows:
        assert scroll <= client and right <= body + 1, (scroll, client, right, body)
