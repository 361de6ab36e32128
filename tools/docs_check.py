"""Look at built docs pages in a headless browser: maths rendered offline, tables that fit.

    python tools/docs_check.py                      # build into a temp dir, check, screenshot
    python tools/docs_check.py --site site --out shots performance reproduction/section-4-1

For each page it loads ``PAGE/index.html`` from the built site in headless Chromium with every
host name unresolvable (so a page that needs the network shows it), lets the page's scripts
run, and reads back from the DOM: the maths elements KaTeX rendered or left raw, the width of
each table against the text column, and whether the page scrolls sideways. It also writes a
screenshot per page (``--out``) to look at. ``tests/test_docs.py`` runs the same checks and
skips when no Chromium is installed (Debian: ``apt-get install -y chromium``).
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
PAGES = ("performance", "reproduction/section-4-1", "tracking", "api/toolkit")
BROWSERS = ("chromium", "chromium-browser", "google-chrome", "chrome")
WINDOW = (1280, 1600)

#: Injected into a copy of the page: the measurements, as JSON, in <pre id="auvoa-probe">.
PROBE_JS = r"""
window.addEventListener("load", function () { setTimeout(function () {
  var article = document.querySelector("article");
  var col = article.getBoundingClientRect().width;
  var tables = [];
  article.querySelectorAll("table").forEach(function (t) {
    var first = t.querySelector("tr");
    tables.push({
      width: t.getBoundingClientRect().width,
      columns: first ? first.children.length : 0,
      box: t.closest(".md-typeset__scrollwrap")
        ? t.closest(".md-typeset__scrollwrap").getBoundingClientRect().width : null
    });
  });
  var raw = 0;
  article.querySelectorAll(".arithmatex").forEach(function (el) {
    if (!el.querySelector(".katex") || /\\\(|\\\[/.test(el.textContent)) { raw += 1; }
  });
  var out = {
    column: col,
    tables: tables,
    maths: article.querySelectorAll(".arithmatex").length,
    katex: article.querySelectorAll(".katex").length,
    katex_errors: article.querySelectorAll(".katex-error").length,
    raw_maths: raw,
    page_scroll_x: document.documentElement.scrollWidth - window.innerWidth
  };
  var pre = document.createElement("pre");
  pre.id = "auvoa-probe";
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
}, 1000); });
"""


def find_browser() -> str | None:
    """The first Chromium-like browser on PATH, or None."""
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    return None


def _base_args(browser: str) -> list[str]:
    w, h = WINDOW
    return [
        browser,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--hide-scrollbars",
        # No network: every host name fails to resolve; file:// pages load as usual.
        "--host-resolver-rules=MAP * ~NOTFOUND",
        f"--window-size={w},{h}",
        "--virtual-time-budget=8000",
    ]


def probe(site: Path, page: str, browser: str) -> dict[str, Any]:
    """Measurements of one built page (see :data:`PROBE_JS`)."""
    index = site / page / "index.html"
    html = index.read_text()
    script = index.parent / "auvoa-probe.js"
    script.write_text(PROBE_JS)
    probed = index.parent / "auvoa-probe.html"
    probed.write_text(html.replace("</body>", '<script src="auvoa-probe.js"></script></body>'))
    try:
        r = subprocess.run(
            [*_base_args(browser), "--dump-dom", probed.as_uri()],
            capture_output=True,
            text=True,
            timeout=300,
        )
    finally:
        script.unlink()
        probed.unlink()
    m = re.search(r'<pre id="auvoa-probe">(.*?)</pre>', r.stdout, re.S)
    if not m:
        raise RuntimeError(f"{page}: no measurements from {browser} (exit {r.returncode})")
    return json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))


def screenshot(site: Path, page: str, out: Path, browser: str) -> Path:
    """A PNG of the page's first screen (``WINDOW``) as the browser draws it."""
    out.parent.mkdir(parents=True, exist_ok=True)
    subprocess.run(
        [*_base_args(browser), f"--screenshot={out}", (site / page / "index.html").as_uri()],
        capture_output=True,
        timeout=300,
        check=True,
    )
    return out


def problems(page: str, m: dict[str, Any], max_fit_columns: int = 8) -> list[str]:
    """What is wrong with a page's measurements: raw or broken maths, a table of at most
    ``max_fit_columns`` columns wider than the text column, a page that scrolls sideways."""
    out = []
    if m["raw_maths"] or m["katex_errors"]:
        out.append(f"{page}: {m['raw_maths']} raw and {m['katex_errors']} failed maths elements")
    for i, t in enumerate(m["tables"]):
        if t["columns"] <= max_fit_columns and t["width"] > m["column"] + 1:
            out.append(
                f"{page}: table {i} ({t['columns']} columns) is {t['width']:.0f} px wide in a "
                f"{m['column']:.0f} px column"
            )
        if t["box"] is not None and t["box"] > m["column"] + 40:
            out.append(f"{page}: table {i}'s scroll box is wider than the column")
    if m["page_scroll_x"] > 0:
        out.append(f"{page}: the page scrolls sideways by {m['page_scroll_x']} px")
    return out


def build(site: Path) -> None:
    subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT,
        check=True,
        timeout=600,
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("pages", nargs="*", default=list(PAGES), help="pages, e.g. performance")
    ap.add_argument("--site", help="a built site (default: build one into a temp dir)")
    ap.add_argument("--out", default="docs-screenshots", help="directory for the screenshots")
    args = ap.parse_args(argv)
    browser = find_browser()
    if browser is None:
        sys.stderr.write("docs_check: no Chromium on PATH (apt-get install -y chromium)\n")
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        site = Path(args.site) if args.site else Path(tmp) / "site"
        if not args.site:
            build(site)
        bad = []
        for page in args.pages:
            m = probe(site, page, browser)
            png = screenshot(site, page, Path(args.out) / f"{page.replace('/', '_')}.png", browser)
            widths = ", ".join(f"{t['width']:.0f}" for t in m["tables"])
            print(
                f"{page}: maths {m['katex']} rendered / {m['maths']} elements, "
                f"column {m['column']:.0f} px, tables [{widths}] px -> {png}"
            )
            bad += problems(page, m)
    for line in bad:
        print(line)
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
