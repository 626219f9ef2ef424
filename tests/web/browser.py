"""What every browser test shares: Debian's chromium under Playwright, and an ``fgcs`` server
process waited for until it answers ``/api/health``."""

import contextlib
import os
import shutil
import subprocess
import time
import urllib.request
from pathlib import Path

import pytest

from tests import ROOT

CHROMIUM = "/usr/bin/chromium"
ARTIFACTS = Path(os.environ.get("FGCS_ARTIFACTS", ROOT / "test-artifacts"))
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update",
                 "--disable-sync"]

needs_chromium = pytest.mark.skipif(
    not Path(CHROMIUM).exists() and not shutil.which("chromium"),
    reason="Debian's chromium is not installed (.ci/run installs it)")



def wait_until_up(proc: subprocess.Popen, base: str, what: str = "the server",
                  timeout_s: float = 30.0, log=None) -> None:
    """Poll ``base``/api/health until it answers; fail with the server's stderr (its pipe, or
    the ``log`` file it writes to) if it died."""
    end = time.monotonic() + timeout_s
    while True:
        try:
            urllib.request.urlopen(f"{base}/api/health", timeout=1)
            return
        except OSError:
            if proc.poll() is not None:
                if log is not None:
                    log.seek(0)
                raise AssertionError((log or proc.stderr).read()) from None
            assert time.monotonic() < end, f"{what} did not start"
            time.sleep(0.2)


def launch(playwright):
    """Debian's chromium, headless (never ``playwright install``)."""
    return playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)


def new_page(browser, errors: list):
    """A 1500x1000 page whose uncaught errors land in ``errors``."""
    page = browser.new_context(viewport={"width": 1500, "height": 1000}).new_page()
    page.on("pageerror", lambda e: errors.append(str(e)))
    return page


@contextlib.contextmanager
def opened(url: str):
    """A ``new_page`` of Debian's chromium at ``url``; on leaving, the browser closes and no
    uncaught page error may have happened."""
    from playwright.sync_api import sync_playwright

    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p:
        browser = launch(p)
        errors: list = []
        page = new_page(browser, errors)
        page.goto(url)
        yield page
        browser.close()
        assert errors == [], errors
