"""The documentation builds with `mkdocs build --strict` (every page, link, anchor, include and
cross-reference), the API reference renders every public module with its docstrings' roles
as links, and the built pages render offline: maths by the local KaTeX, tables that fit the
column (checked in headless Chromium when one is installed: `apt-get install -y chromium`)."""

import importlib.util
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HAVE_MKDOCS = not (shutil.which("mkdocs") is None and sys.prefix == sys.base_prefix)


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> tuple[subprocess.CompletedProcess, Path]:
    """One strict build for the tests of this module: (the mkdocs run, the site directory)."""
    site = tmp_path_factory.mktemp("docs") / "site"
    r = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    return r, site


def _tool(name: str):
    """A script of tools/ (not a package module), loaded from its file."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "tools" / f"{name}.py")
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _docs_check():
    """tools/docs_check.py, the documented browser check."""
    return _tool("docs_check")


@pytest.mark.skipif(not HAVE_MKDOCS, reason="mkdocs not installed")
def test_mkdocs_build_strict(built):
    r, site = built
    assert r.returncode == 0, r.stdout + r.stderr
    # The maths come from the local KaTeX copy, nothing from a CDN.
    assert (site / "assets" / "katex" / "katex.min.js").is_file()
    assert any((site / "assets" / "katex" / "fonts").glob("*.woff2"))
    for page in site.rglob("*.html"):
        text = page.read_text()
        assert "unpkg.com" not in text and "cdn.jsdelivr" not in text, page
        assert "fonts.googleapis.com" not in text, page


@pytest.mark.skipif(not HAVE_MKDOCS, reason="mkdocs not installed")
def test_api_reference_has_every_public_module_and_no_raw_roles(built):
    r, site = built
    assert r.returncode == 0, r.stdout + r.stderr
    api = _tool("mkdocs_api")
    pages = {p: (site / "api" / p / "index.html").read_text() for p in api.PACKAGES}
    for package, html in pages.items():
        modules = api.public_modules(package)
        assert len(modules) > 5, package
        for mod in modules:
            assert f'id="{mod}"' in html, f"{mod} is not on api/{package}"
        # No Sphinx role left as typed: every :class:`x` became a link or code.
        raw = re.findall(r":(?:class|func|mod|meth|attr|data|exc|obj|math):(?:`|<code>)", html)
        assert not raw, (package, len(raw))
        assert html.count('class="autorefs') > 20, package  # the roles became links
    toolkit, solvers = pages["toolkit"], pages["solvers"]
    for cls in ("ScdSapfPlanner", "TapfPlanner", "VoPlanner", "DwaPlanner", "SbmpcPlanner"):
        assert re.search(rf'id="toolkit\.planners\.[a-z_]+\.{cls}"', toolkit), cls
    for plant in ("Eq1Plant", "Eq2Plant"):
        assert f'id="toolkit.plant.{plant}"' in toolkit, plant
    for solver in ("sa", "dual_annealing", "gradient", "mpc", "qp", "registry"):
        assert f'id="solvers.{solver}"' in solvers, solver
    assert "Simulate one episode." in toolkit  # a docstring's text, rendered
    # The map page links into the reference.
    assert (
        'href="toolkit/#toolkit.simulation.run_episode"'
        in (site / "api" / "index.html").read_text()
    )


def test_the_roles_extension_links_resolves_and_warns(caplog):
    import griffe

    ext = _tool("griffe_sphinx_roles")
    pkg = griffe.load("toolkit", search_paths=[str(ROOT)], resolve_aliases=False)
    ext._walk(pkg, set(), {})
    mod = pkg["simulation"]
    fn = mod["run_episode"]
    # A name resolved in its module's scope; an alias followed to where it is defined.
    assert ext.rewrite(mod, ":func:`toolkit.vehicle.rollout`") == (
        "[`toolkit.vehicle.rollout()`][toolkit.vehicle.rollout]"
    )
    assert ext.rewrite(fn, ":class:`~toolkit.tracking.TrackerConfig`") == (
        "[`TrackerConfig`][toolkit.tracking.bank.TrackerConfig]"
    )
    assert ext.rewrite(fn, ":class:`SimConfig`") == "[`SimConfig`][toolkit.simulation.SimConfig]"
    # Private and foreign names are code; maths is KaTeX's.
    assert ext.rewrite(fn, ":func:`_true_positions`") == "`_true_positions()`"
    assert ext.rewrite(fn, ":class:`numpy.random.Generator`") == "`numpy.random.Generator`"
    assert ext.rewrite(fn, ":math:`x^2`") == "$x^2$"
    # A #: comment is the attribute's docstring, so :data: links can find it.
    assert pkg["limits"].members, "toolkit.limits has members"
    # A name that resolves nowhere is a warning, which fails mkdocs build --strict.
    with caplog.at_level("WARNING"):
        assert ext.rewrite(fn, ":func:`no_such_function`") == "`no_such_function()`"
    assert "no_such_function" in caplog.text


@pytest.mark.skipif(not HAVE_MKDOCS, reason="mkdocs not installed")
def test_strict_build_fails_on_a_dead_cross_reference_or_anchor(tmp_path):
    """The site's own settings (validation, mkdocstrings, the roles extension) on a two-page
    site with a dead cross-reference and a dead anchor: the strict build fails, naming both."""
    import yaml

    cfg = yaml.load((ROOT / "mkdocs.yml").read_text(), Loader=yaml.Loader)
    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "index.md").write_text(
        "# Home\n\nSee [the gone object][toolkit.simulation.no_such_thing] and "
        "[a gone heading](other.md#no-such-heading).\n\n::: toolkit.errors\n"
    )
    (docs / "other.md").write_text("# Other\n\n## A heading\n")
    cfg.update(docs_dir=str(docs), site_dir=str(tmp_path / "site"), nav=["index.md", "other.md"])
    cfg["hooks"] = []  # no KaTeX download, no generated API pages
    cfg.pop("exclude_docs", None)
    for k in ("extra_javascript", "extra_css"):
        cfg.pop(k, None)
    handler = cfg["plugins"][1]["mkdocstrings"]["handlers"]["python"]
    handler["paths"] = [str(ROOT)]
    handler["options"]["extensions"] = [str(ROOT / "tools" / "griffe_sphinx_roles.py")]
    (tmp_path / "mkdocs.yml").write_text(yaml.dump(cfg))
    r = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(tmp_path / "mkdocs.yml")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    out = r.stdout + r.stderr
    assert r.returncode != 0, out
    assert "toolkit.simulation.no_such_thing" in out
    assert "no-such-heading" in out


@pytest.mark.skipif(not HAVE_MKDOCS, reason="mkdocs not installed")
def test_pages_render_offline_in_a_browser(built, tmp_path: Path):
    docs_check = _docs_check()
    browser = docs_check.find_browser()
    if browser is None:
        pytest.skip("no Chromium installed (apt-get install -y chromium)")
    r, site = built
    assert r.returncode == 0, r.stdout + r.stderr
    bad = []
    for page in docs_check.PAGES:
        m = docs_check.probe(site, page, browser)
        assert m["maths"] == 0 or m["katex"] >= m["maths"], (page, m)
        assert m["tables"], page
        bad += docs_check.problems(page, m)
    assert not bad, bad
    png = docs_check.screenshot(site, "api/toolkit", tmp_path / "p.png", browser)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_every_generated_page_names_its_command():
    for page in [
        *(ROOT / "docs" / "generated").glob("*.md"),
        *(ROOT / "docs" / "reproduction").glob("section-*.md"),
    ]:
        head = page.read_text().splitlines()[:4]
        assert any("generated by `" in line for line in head), page
