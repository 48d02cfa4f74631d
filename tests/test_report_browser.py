"""hsv report in a real browser (issue 23): headless Chromium opens a run report and a campaign report.

Chromium is Debian's ``chromium`` package (``.ci/run`` installs it): these tests fail, never skip, without it.
The page is served by a local server that is also the browser's proxy, so every request the browser makes
is seen: the page must make none besides itself (a request naming the page as its referrer, or to any host
but the page's and the browser's own update/sign-in services, fails), and the browser's log must hold no
console message (a Content-Security-Policy violation would be one).  A control page with an external image
shows that the harness does see such a fetch.  The screenshots are kept in ``tmp_path`` (and copied to
``$HSV_REPORT_SCREENSHOTS`` when set).
"""
import http.server
import os
import re
import shutil
import subprocess
import threading
from pathlib import Path

import pytest

from tests.test_report import make_campaign, make_run, summary_cells, table_worst, worst_ids

#: Hosts the browser itself contacts at start-up whatever the page (component updates, sign-in, time).
BROWSER_SERVICES = {"update.googleapis.com", "accounts.google.com", "clients2.google.com",
                    "optimizationguide-pa.googleapis.com", "safebrowsingohttpgateway.googleapis.com"}
PAGE_HOST = "127.0.0.1"


def chromium() -> str:
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    pytest.fail("headless Chromium is needed for the report's browser test: apt-get install chromium "
                "(.ci/run installs it)")


class _Recorder(http.server.BaseHTTPRequestHandler):
    """Origin of the page and proxy of everything else: records each request (method, target, referrer)."""

    page: bytes = b""
    seen: list = []

    def do_GET(self):  # noqa: N802 - the http.server interface
        self.seen.append(("GET", self.path, self.headers.get("Referer")))
        if self.path.rstrip("/").endswith("/report.html"):
            self.send_response(200)
            self.send_header("Content-Type", "text/html; charset=utf-8")
            self.end_headers()
            self.wfile.write(self.page)
        else:
            self.send_response(404)
            self.end_headers()

    def do_CONNECT(self):  # noqa: N802
        self.seen.append(("CONNECT", self.path, self.headers.get("Referer")))
        self.send_response(403)
        self.end_headers()

    def log_message(self, *args):
        pass


def browse(html: bytes, profile: Path, *flags) -> tuple:
    """Open ``html`` in headless Chromium through the recording proxy; return (stdout, stderr, requests, url)."""
    handler = type("Recorder", (_Recorder,), {"page": html, "seen": []})
    server = http.server.ThreadingHTTPServer((PAGE_HOST, 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    port = server.server_address[1]
    url = f"http://{PAGE_HOST}:{port}/report.html"
    cmd = [chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--no-default-browser-check",
           "--disable-extensions", "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--disable-default-apps", "--no-pings", "--disable-features=NetworkTimeServiceQuerying,OptimizationHints,"
           "Translate,MediaRouter", f"--proxy-server=http://{PAGE_HOST}:{port}", "--proxy-bypass-list=<-loopback>",
           f"--user-data-dir={profile}", "--enable-logging=stderr", "--v=0", *flags, url]
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    finally:
        server.shutdown()
        server.server_close()
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stdout, r.stderr, list(handler.seen), url


def page_fetches(seen: list, url: str) -> list:
    """The requests the page made: any with a referrer, any to a host that is neither the page's nor the browser's."""
    out = []
    for method, target, referrer in seen:
        if target == url or (method == "GET" and target == "/report.html"):
            continue
        host = re.sub(r"^https?://", "", target).split("/")[0].split(":")[0]
        if referrer or host not in BROWSER_SERVICES:
            out.append((method, target, referrer))
    return out


def console_messages(stderr: str) -> list:
    return [line for line in stderr.splitlines() if ":CONSOLE" in line]


def check_in_browser(html_path: Path, tmp_path: Path, name: str) -> str:
    """Dump the DOM and take a desktop and a phone-width screenshot; check nothing was fetched or logged."""
    html = html_path.read_bytes()
    dom, err, seen, url = browse(html, tmp_path / f"{name}-profile", "--dump-dom")
    assert page_fetches(seen, url) == [], page_fetches(seen, url)
    assert (("GET", url, None) in seen or ("GET", "/report.html", None) in seen), seen  # it did load the page
    assert console_messages(err) == []
    for tag, size in (("desktop", "1100,3200"), ("phone", "390,3200")):
        shot = tmp_path / f"{name}-{tag}.png"
        _, err, seen, url = browse(html, tmp_path / f"{name}-profile-{tag}", f"--screenshot={shot}",
                                   f"--window-size={size}", "--hide-scrollbars")
        assert page_fetches(seen, url) == [] and console_messages(err) == []
        assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 20_000
        if os.environ.get("HSV_REPORT_SCREENSHOTS"):
            keep = Path(os.environ["HSV_REPORT_SCREENSHOTS"])
            keep.mkdir(parents=True, exist_ok=True)
            shutil.copy(shot, keep / shot.name)
    return dom


def test_the_harness_sees_a_page_that_fetches(tmp_path):
    page = b'<!DOCTYPE html><html><body><p>control</p><img src="http://example.invalid/x.png"></body></html>'
    dom, err, seen, url = browse(page, tmp_path / "profile", "--dump-dom")
    assert "control" in dom
    assert any("example.invalid" in target for _, target, _ in page_fetches(seen, url)), seen
    strict = (b"<!DOCTYPE html><html><head><meta http-equiv=\"Content-Security-Policy\" content=\"default-src "
              b"'none'\"></head><body><img src=\"http://example.invalid/x.png\"></body></html>")
    _, err, _, _ = browse(strict, tmp_path / "profile2", "--dump-dom")
    assert any("Content Security Policy" in line for line in console_messages(err)), err[-2000:]


def test_run_report_in_chromium_shows_metrics_json_and_fetches_nothing(tmp_path):
    import json
    run_dir = make_run(tmp_path / "run")
    dom = check_in_browser(run_dir / "report.html", tmp_path, "run")
    metrics = json.loads((run_dir / "metrics.json").read_text())["runs"][0]
    cells = summary_cells(dom)
    assert cells and all(value == metrics[key] and shown == format(metrics[key], ".6g")
                         for key, (shown, value) in cells.items())
    assert dom.count("<svg") == 4 and "<img" not in dom


def test_campaign_report_in_chromium_lists_the_tables_worst_runs_and_fetches_nothing(tmp_path):
    folder = make_campaign(tmp_path / "mc")
    dom = check_in_browser(folder / "report.html", tmp_path, "campaign")
    assert worst_ids(dom) == table_worst(folder)
    assert dom.count("<svg") == 3 and "<img" not in dom
    assert "seed-00005" in dom[dom.index('id="failed-table"'):]
