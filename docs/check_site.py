"""Check a built docs site: self-contained, with every formula rendered.

Usage: ``python docs/check_site.py SITE_DIR``. Opens every HTML page of the site, one
after the other, in one headless Chromium session whose only network is a local proxy:
the proxy serves the site as ``http://site.invalid/`` and refuses every other request.
Each page is served with a report-only Content-Security-Policy that allows the site
alone, so any load from outside it (a script, a stylesheet, a font, an image, a
fetch) is seen by the page. Fails (exit 1, one line per problem, naming the page) when

- a page's HTML names a script or stylesheet on another host, or the page tried to
  load anything from outside the site;
- a page's text, outside rendered math and outside code, still holds LaTeX: a math
  delimiter (``\\(``, ``\\)``, ``\\[``, ``\\]``, ``$$``, a ``$`` against a symbol), a TeX
  control sequence (``\\frac``, ``\\tau``), a script group (``_{``, ``^{``) or reST math
  (``:math:``, ``.. math::``, as mkdocstrings leaves a docstring's math);
- a formula's MathML holds the marks of a failed conversion: an ``<merror>``, a TeX
  command latex2mathml did not know (kept as ``<mi>\\foo</mi>``), a stray alignment
  ``&``, or a ``<math>`` the browser did not take for MathML or drew with no width;
- the concepts page has no MathML at all (the math hook, docs/math_hook.py, did not run).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import threading
import time
from html.parser import HTMLParser
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlsplit

MATH_PAGE = "concepts/index.html"
SITE_HOST = "site.invalid"
HARNESS = "/.check_site/harness.html"
RESULT = "/.check_site/result"
TIMEOUT_S = 240.0
PAGE_TIMEOUT_S = 30.0
_CSP = "default-src 'self' data: blob: 'unsafe-inline' 'unsafe-eval'"
# First in each page's <head>: records the page's CSP violations (loads from outside).
_WATCH = (
    b"<script>window.__checkSiteBlocked = [];"
    b'addEventListener("securitypolicyviolation", (e) => window.__checkSiteBlocked.push('
    b'e.blockedURI + " (" + e.effectiveDirective + ")"));</script>'
)
_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".css": "text/css",
    ".js": "text/javascript",
    ".json": "application/json",
    ".svg": "image/svg+xml",
    ".png": "image/png",
    ".gif": "image/gif",
    ".jpg": "image/jpeg",
    ".ico": "image/x-icon",
    ".woff2": "font/woff2",
    ".xml": "application/xml",
}

# Runs in the harness page: loads each page of PAGES in an iframe, one after the
# other, and posts what it found on each, as JSON, to RESULT.
_HARNESS_JS = r"""
const RAW = [
  [/\\[()\[\]]/, "a math delimiter"],
  [/\$\$/, "a math delimiter"],
  [/\$[^\s$\d.,;:)]|[^\s$(]\$/, "a $ delimiter"],
  [/:math:|\.\. math::/, "reST math"],
  [/\\[A-Za-z]+/, "a TeX control sequence"],
  [/[_^]\{/, "a TeX script group"],
];
const HIDDEN = "script,style,noscript,template,textarea";
const VERBATIM = "code,pre";
const BLOCK = "p,li,td,th,dt,dd,h1,h2,h3,h4,h5,h6,figcaption,blockquote,summary,div,nav,body";

function snippet(text, at) {
  const start = Math.max(0, at - 40);
  return (start ? "..." : "") + text.slice(start, at + 60).replace(/\s+/g, " ");
}

// The text of each block, as shown (code and a mark for each formula included) and
// as scanned (code and formulas blanked out), the two aligned character by character.
function blockTexts(doc) {
  const blocks = new Map();
  const walker = doc.createTreeWalker(doc.body, NodeFilter.SHOW_TEXT);
  let lastMath = null;
  for (let node = walker.nextNode(); node; node = walker.nextNode()) {
    const parent = node.parentElement;
    if (!parent || parent.closest(HIDDEN)) continue;
    const math = parent.closest("math");
    if (math === lastMath && math) continue;
    lastMath = math;
    const block = (math || parent).closest(BLOCK);
    const text = blocks.get(block) || {shown: "", scanned: ""};
    const shown = math ? "<math>" : node.data;
    const scanned = math || parent.closest(VERBATIM) ? " ".repeat(shown.length) : shown;
    blocks.set(block, {shown: text.shown + shown, scanned: text.scanned + scanned});
  }
  return blocks.values();
}

function rawLatex(doc) {
  const found = [];
  for (const {shown, scanned} of blockTexts(doc)) {
    for (const [pattern, what] of RAW) {
      const match = pattern.exec(scanned);
      if (match) {
        found.push(`raw LaTeX (${what} ${JSON.stringify(match[0])}) in the text: ` +
          JSON.stringify(snippet(shown, match.index)));
        break;
      }
    }
  }
  return found;
}

function brokenMath(doc) {
  const found = [];
  const MathML = doc.defaultView.MathMLElement;
  for (const math of doc.querySelectorAll("math")) {
    let why = null;
    if (!MathML || !(math instanceof MathML)) why = "not parsed as MathML";
    else if (math.querySelector("merror")) why = "an <merror>";
    else {
      for (const token of math.querySelectorAll("mi,mo,mn")) {
        const t = token.textContent.trim();
        if (/^\\[A-Za-z]+$/.test(t)) { why = `an unknown TeX command ${t}`; break; }
        if (t === "&") { why = "a stray alignment &"; break; }
      }
    }
    if (!why && math.getClientRects().length && !math.getBoundingClientRect().width) {
      why = "drawn with no width";
    }
    const text = math.textContent.replace(/\s+/g, " ").trim().slice(0, 80);
    if (why) found.push(`formula not rendered (${why}): ${JSON.stringify(text)}`);
  }
  return found;
}

async function check(path) {
  const frame = document.createElement("iframe");
  frame.style.width = "1280px";
  frame.style.height = "900px";
  const loaded = new Promise((resolve) => { frame.onload = () => resolve(true); });
  const late = new Promise((resolve) => setTimeout(() => resolve(false), PAGE_TIMEOUT_MS));
  frame.src = "/" + path;
  document.body.appendChild(frame);
  const ok = await Promise.race([loaded, late]);
  await new Promise((resolve) => setTimeout(resolve, 50));
  let result;
  try {
    if (!ok) throw new Error(`it did not load within ${PAGE_TIMEOUT_MS / 1000} s`);
    const doc = frame.contentDocument;
    const blocked = frame.contentWindow.__checkSiteBlocked || ["(the watch did not run)"];
    result = {
      found: [
        ...[...new Set(blocked)].map((b) => `loads from outside the site: ${b}`),
        ...rawLatex(doc),
        ...brokenMath(doc),
      ],
      math: doc.querySelectorAll("math").length,
    };
  } catch (err) {
    result = {found: [`could not be inspected: ${err.message}`], math: 0};
  }
  frame.remove();
  return result;
}

(async () => {
  const results = {};
  for (const path of PAGES) results[path] = await check(path);
  await fetch(RESULT, {method: "POST", body: JSON.stringify(results)});
})();
"""


class _Page(HTMLParser):
    """Collects the scripts and stylesheets a page's HTML loads from another host."""

    def __init__(self) -> None:
        super().__init__()
        self.external: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        values = dict(attrs)
        link = values.get("src") if tag == "script" else None
        if tag == "link" and values.get("rel") in ("stylesheet", "preload", "modulepreload"):
            link = values.get("href")
        if link and link.startswith(("http:", "https:", "//")):
            self.external.append(f"<{tag}> {link}")


class _Proxy(ThreadingHTTPServer):
    """The browser's only network: serves ``site`` as ``SITE_HOST``, refuses the rest.

    Takes the harness's result (a POST to ``RESULT``) into ``result`` and sets ``done``.
    """

    daemon_threads = True

    def __init__(self, site: Path, harness: bytes) -> None:
        super().__init__(("127.0.0.1", 0), _Handler)
        self.site = site.resolve()
        self.harness = harness
        self.result: dict[str, dict] = {}
        self.done = threading.Event()


class _Handler(BaseHTTPRequestHandler):
    server: _Proxy

    def log_message(self, *args: object) -> None:
        """Quiet: the check reports what the pages did, not each request."""

    def do_CONNECT(self) -> None:
        self.send_error(403, "check_site: no network")

    def do_POST(self) -> None:
        url = urlsplit(self.path)
        body = self.rfile.read(int(self.headers.get("Content-Length", 0)))
        if url.hostname != SITE_HOST or url.path != RESULT:
            self.send_error(403, "check_site: no network")
            return
        self.server.result = json.loads(body)
        self.server.done.set()
        self._send(204, "text/plain", b"")

    def do_GET(self) -> None:
        url = urlsplit(self.path)
        if url.hostname != SITE_HOST:
            self.send_error(403, "check_site: no network")
            return
        path = unquote(url.path)
        if path == HARNESS:
            self._send(200, _TYPES[".html"], self.server.harness)
            return
        file = (self.server.site / path.lstrip("/")).resolve()
        if file.is_dir():
            file = file / "index.html"
        if not file.is_relative_to(self.server.site) or not file.is_file():
            self._send(404, "text/plain", b"not found")
            return
        body = file.read_bytes()
        if file.suffix == ".html":
            body = body.replace(b"<head>", b"<head>" + _WATCH, 1)
        self._send(200, _TYPES.get(file.suffix, "application/octet-stream"), body)

    def _send(self, status: int, kind: str, body: bytes) -> None:
        self.send_response(status)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "max-age=3600")
        self.send_header("Content-Security-Policy-Report-Only", _CSP)
        self.end_headers()
        self.wfile.write(body)


def _harness(pages: list[str]) -> bytes:
    script = (
        f"const PAGES = {json.dumps(pages)};\nconst RESULT = {json.dumps(RESULT)};\n"
        f"const PAGE_TIMEOUT_MS = {PAGE_TIMEOUT_S * 1000:.0f};\n"
    )
    html = f"<!doctype html><html><head></head><body><script>{script}{_HARNESS_JS}</script>"
    return f"{html}</body></html>".encode()


def browse(site: Path, pages: list[str]) -> dict[str, dict]:
    """Open ``pages`` (paths relative to ``site``) in one offline headless Chromium.

    Returns, for each page, what the harness found (``found``, lines) and its number of
    ``<math>`` elements (``math``).
    """
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        raise SystemExit("check_site: chromium not found (Debian package 'chromium')")
    proxy = _Proxy(site, _harness(pages))
    threading.Thread(target=proxy.serve_forever, daemon=True).start()
    command = [
        browser,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-extensions",
        f"--proxy-server=http://127.0.0.1:{proxy.server_address[1]}",
        "--proxy-bypass-list=<-loopback>",
        "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
        f"http://{SITE_HOST}{HARNESS}",
    ]
    chromium = subprocess.Popen(
        command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    try:
        deadline = time.monotonic() + TIMEOUT_S
        while not proxy.done.wait(0.2):
            if chromium.poll() is not None or time.monotonic() > deadline:
                break
    finally:
        chromium.terminate()
        try:
            _, stderr = chromium.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            chromium.kill()
            _, stderr = chromium.communicate()
        proxy.shutdown()
        proxy.server_close()
    if not proxy.done.is_set():
        raise SystemExit(f"check_site: chromium did not check the pages: {stderr[-400:]}")
    return proxy.result


def problems(site: Path) -> list[str]:
    """Every problem of the site at ``site``; empty when it passes."""
    found = []
    pages = sorted(p.relative_to(site).as_posix() for p in site.rglob("*.html"))
    for page in pages:
        parsed = _Page()
        parsed.feed((site / page).read_text(errors="replace"))
        found += [f"{page}: loads {resource}" for resource in parsed.external]
    if MATH_PAGE not in pages:
        found.append(f"{MATH_PAGE}: missing")
    results = browse(site, pages)
    for page in pages:
        found += [f"{page}: {line}" for line in results[page]["found"]]
    if results.get(MATH_PAGE, {"math": 0})["math"] == 0:
        found.append(f"{MATH_PAGE}: no rendered math (no <math> element)")
    return found


def main() -> int:
    if len(sys.argv) != 2 or not Path(sys.argv[1]).is_dir():
        print("usage: python docs/check_site.py SITE_DIR (a built mkdocs site)", file=sys.stderr)
        return 2
    site = Path(sys.argv[1])
    start = time.monotonic()
    found = problems(site)
    for line in found:
        print(f"check_site: {line}", file=sys.stderr)
    if not found:
        count = sum(1 for _ in site.rglob("*.html"))
        print(
            f"check_site: {count} pages self-contained, every formula rendered "
            f"({time.monotonic() - start:.1f} s)"
        )
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
