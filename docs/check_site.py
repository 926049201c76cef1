"""Check a built docs site: self-contained, with its formulas rendered.

Usage: ``python docs/check_site.py SITE_DIR``. Fails (exit 1, one line per problem)
when a page loads a script or stylesheet from outside the site, or when the
concepts page, opened in headless Chromium with the network cut off, still shows
raw LaTeX delimiters in its text or has no MathML.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

MATH_PAGE = Path("concepts") / "index.html"
_HIDDEN = {"script", "style", "noscript", "template"}


class _Page(HTMLParser):
    """Collects a page's external resources, visible text and MathML count."""

    def __init__(self) -> None:
        super().__init__()
        self.external: list[str] = []
        self.text: list[str] = []
        self.math = 0
        self._hidden = 0

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        values = dict(attrs)
        if tag == "math":
            self.math += 1
        link = values.get("src") if tag == "script" else None
        if tag == "link" and values.get("rel") in ("stylesheet", "preload", "modulepreload"):
            link = values.get("href")
        if link and link.startswith(("http:", "https:", "//")):
            self.external.append(f"<{tag}> {link}")
        if tag in _HIDDEN:
            self._hidden += 1

    def handle_endtag(self, tag: str) -> None:
        if tag in _HIDDEN:
            self._hidden -= 1

    def handle_data(self, data: str) -> None:
        if not self._hidden:
            self.text.append(data)


def _parse(html: str) -> _Page:
    page = _Page()
    page.feed(html)
    return page


def rendered_dom(page: Path) -> str:
    """The DOM of ``page`` after Chromium loaded it offline (headless, no network)."""
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        raise SystemExit("check_site: chromium not found (Debian package 'chromium')")
    command = [
        browser,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--host-resolver-rules=MAP * ~NOTFOUND",
        "--virtual-time-budget=5000",
        "--dump-dom",
        page.resolve().as_uri(),
    ]
    done = subprocess.run(command, capture_output=True, text=True, timeout=120, check=False)
    if done.returncode != 0 or "<html" not in done.stdout:
        raise SystemExit(f"check_site: chromium failed on {page}: {done.stderr.strip()[-300:]}")
    return done.stdout


def problems(site: Path) -> list[str]:
    """Every problem of the site at ``site``; empty when it passes."""
    found = []
    for html_file in sorted(site.rglob("*.html")):
        for resource in _parse(html_file.read_text(errors="replace")).external:
            found.append(f"{html_file.relative_to(site)}: loads {resource}")
    page = site / MATH_PAGE
    if not page.is_file():
        return [*found, f"{MATH_PAGE}: missing"]
    dom = _parse(rendered_dom(page))
    text = "".join(dom.text)
    for delimiter in ("\\(", "\\["):
        if delimiter in text:
            k = text.index(delimiter)
            found.append(f"{MATH_PAGE}: raw LaTeX in the rendered text: {text[k : k + 40]!r}")
    if dom.math == 0:
        found.append(f"{MATH_PAGE}: no rendered math (no <math> element)")
    return found


def main() -> int:
    if len(sys.argv) != 2 or not Path(sys.argv[1]).is_dir():
        print("usage: python docs/check_site.py SITE_DIR (a built mkdocs site)", file=sys.stderr)
        return 2
    found = problems(Path(sys.argv[1]))
    for line in found:
        print(f"check_site: {line}", file=sys.stderr)
    if not found:
        print(f"check_site: self-contained, math rendered ({MATH_PAGE})")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
