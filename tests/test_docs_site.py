"""The documentation site (``docs/_build/html``, built by the README's Documentation command)
browsed in headless Chromium: every page loads without a JavaScript error, every internal link
and anchor resolves, nothing is fetched from outside the site, and the notebook 04 page shows
its figures (screenshot in ``docs/_build/screenshots/``)."""
import shutil
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest

from prerequisites import require

pytestmark = pytest.mark.slow
SITE = Path(__file__).resolve().parents[1] / "docs" / "_build" / "html"
BUILD = "python3 -m sphinx -W -b html docs docs/_build/html"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update",
                 "--disable-sync"]


class _Anchors(HTMLParser):
    """The ids and names a page defines (link targets) and the links and resources it uses."""

    def __init__(self):
        super().__init__()
        self.ids, self.links, self.resources = set(), [], []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        for key in ("id", "name"):
            if a.get(key):
                self.ids.add(a[key])
        if tag == "a" and a.get("href"):
            self.links.append(a["href"])
        for key in ("src",) + (("href",) if tag == "link" else ()):
            if a.get(key):
                self.resources.append(a[key])


def _parse(path):
    p = _Anchors()
    p.feed(path.read_text(encoding="utf-8"))
    return p


def _pages():
    return sorted(p for p in SITE.rglob("*.html") if "_static" not in p.parts)


@pytest.fixture(scope="module")
def site():
    require((SITE / "index.html").is_file(), f"the site is not built: {BUILD}")
    return SITE


def test_internal_links_and_anchors_resolve(site):
    parsed, broken = {}, []
    for page in _pages():
        for href in _parse(page).links:
            url = urlparse(href)
            if url.scheme or href.startswith("//") or href.startswith("mailto:"):
                continue
            target = (page.parent / unquote(url.path)).resolve() if url.path else page
            if target.is_dir():
                target = target / "index.html"
            if not target.is_file():
                broken.append(f"{page.relative_to(site)}: {href} (no file)")
                continue
            if url.fragment and target.suffix == ".html":
                ids = parsed.setdefault(target, _parse(target).ids)
                if unquote(url.fragment) not in ids:
                    broken.append(f"{page.relative_to(site)}: {href} (no anchor)")
    assert not broken, "\n".join(broken[:40])


def test_nothing_fetched_from_outside(site):
    outside = [f"{page.relative_to(site)}: {src}" for page in _pages()
               for src in _parse(page).resources if urlparse(src).scheme in ("http", "https")]
    assert not outside, "\n".join(outside[:40])


def test_pages_load_without_javascript_errors_and_the_notebook_shows_figures(site):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    require(chromium is not None, "Debian's chromium is not installed (apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        require(False, "playwright is not installed (the docs extra: pip install -e '.[docs]')")
    errors = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1280, "height": 900})
        page.on("pageerror", lambda e: errors.append(f"{page.url}: {e}"))
        page.on("console", lambda m: errors.append(f"{page.url}: console {m.text}")
                if m.type == "error" else None)
        page.on("requestfailed", lambda r: errors.append(f"{page.url}: failed {r.url}"))
        for html in _pages():
            page.goto(html.as_uri(), wait_until="load")
        nb = next(site.rglob("04_digital_lift_lower.html"), None)
        assert nb is not None, "the notebook 04 page is missing"
        page.goto(nb.as_uri(), wait_until="load")
        figures = page.eval_on_selector_all(
            "img", "els => els.filter(e => e.complete && e.naturalWidth > 100).length")
        shots = site.parent / "screenshots"
        shots.mkdir(exist_ok=True)
        page.screenshot(path=str(shots / "04_digital_lift_lower.png"), full_page=True)
        browser.close()
    assert not errors, "\n".join(errors[:40])
    assert figures >= 1, "the notebook 04 page shows no figure (was it executed at build time?)"
