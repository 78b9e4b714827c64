"""The HTML report in headless Chromium: it loads with no console errors and its 3D preview
draws a non-empty picture (checked on a screenshot of the canvas).

`check_report_in_browser(path)` is the reusable check (the demo's test calls it on
`DIR/report.html`). Needs the Debian packages chromium and chromium-driver and the pip package
selenium.
"""
import os
import pathlib
import shutil
import struct
import subprocess
import tempfile
import zlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
CHROMEDRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"


def decode_png(data):
    """Decodes an 8-bit, non-interlaced RGB or RGBA PNG into (width, height, channels, rows)."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat, width = 8, b"", None
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            width, height, depth, color, _, _, interlace = struct.unpack(">IIBBBBB", body)
            assert depth == 8 and color in (2, 6) and interlace == 0, (depth, color, interlace)
            channels = 3 if color == 2 else 4
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    raw = zlib.decompress(idat)
    stride = width * channels
    rows, prev = [], bytearray(stride)
    for y in range(height):
        f, line = raw[y * (stride + 1)], bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - channels] if i >= channels else 0
            b = prev[i]
            c = prev[i - channels] if i >= channels else 0
            if f == 1:
                line[i] = (line[i] + a) & 255
            elif f == 2:
                line[i] = (line[i] + b) & 255
            elif f == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append(bytes(line))
        prev = line
    return width, height, channels, rows


def non_background_fraction(png):
    """Fraction of pixels that differ from the most common colour (the background)."""
    width, height, channels, rows = decode_png(png)
    counts = {}
    for row in rows:
        for x in range(0, width * channels, channels):
            px = row[x:x + 3]
            counts[px] = counts.get(px, 0) + 1
    background = max(counts.values())
    return 1.0 - background / float(width * height)


def check_report_in_browser(html_path, timeout=60):
    """Opens the report in headless Chromium. Returns (severe console messages, fraction of
    non-background pixels in the 3D canvas screenshot, number of SVG plots)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    profile = tempfile.mkdtemp(prefix="syncscan-chromium-")
    for a in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
              "--disable-background-networking", "--disable-component-update", "--disable-sync",
              "--disable-dev-shm-usage", "--window-size=1200,2400", f"--user-data-dir={profile}"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    try:
        driver.set_page_load_timeout(timeout)
        driver.get(pathlib.Path(html_path).resolve().as_uri())
        canvases = driver.find_elements(By.ID, "view")
        fraction = 0.0
        if canvases:
            # Watchdog, not a timing assertion: the preview sets data-drawn when it has drawn.
            WebDriverWait(driver, timeout).until(lambda d: d.execute_script(
                "var c = document.getElementById('view'); return c && c.dataset.drawn;"))
            # A long report (many streams) puts the canvas below the window: bring it into view.
            driver.execute_script("arguments[0].scrollIntoView({block: 'center'});", canvases[0])
            fraction = non_background_fraction(canvases[0].screenshot_as_png)
        plots = len(driver.find_elements(By.CSS_SELECTOR, "svg.plot"))
        severe = [e for e in driver.get_log("browser") if e.get("level") == "SEVERE"]
        return severe, fraction, plots
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def browser_available():
    return os.path.exists(CHROMEDRIVER) and os.path.exists(CHROMIUM)


needs_browser = pytest.mark.skipif(not browser_available(), reason="chromium and chromium-driver are not installed")


@pytest.fixture(scope="session")
def example_report(tmp_path_factory):
    """A report written by `cargo run -p syncscan-report --example report`."""
    out = tmp_path_factory.mktemp("report") / "report.html"
    subprocess.run(["cargo", "run", "-q", "-p", "syncscan-report", "--example", "report", "--", str(out)],
                   cwd=ROOT, check=True)
    return out


def test_report_is_self_contained(example_report):
    html = example_report.read_text()
    assert html.startswith("<!DOCTYPE html>")
    # Nothing fetched: no external scripts, styles, images or fonts.
    for needle in ("src=", "href=", "@import", "url("):
        assert needle not in html, needle
    for stream in ("lsp", "tracker", "rgb"):
        assert stream in html
    assert html.count('<svg class="plot"') >= 5  # 3 histograms, latency, rates and drops


@needs_browser
def test_report_loads_without_console_errors_and_draws_3d(example_report):
    severe, fraction, plots = check_report_in_browser(example_report)
    assert severe == [], severe
    assert plots >= 5
    assert fraction > 0.05, f"3D preview looks empty: {fraction:.3%} non-background pixels"


@needs_browser
def test_browser_check_detects_errors_and_blank_canvas(tmp_path):
    """The check itself can fail: a page with a script error and a blank canvas is caught."""
    page = tmp_path / "broken.html"
    page.write_text("<!DOCTYPE html><html><body><canvas id='view' width='200' height='100'></canvas>"
                    "<script>document.getElementById('view').dataset.drawn='1'; undefinedFunction();</script>"
                    "</body></html>")
    severe, fraction, plots = check_report_in_browser(page)
    assert severe, "a thrown error must show up as a SEVERE console message"
    assert fraction < 0.01
    assert plots == 0
