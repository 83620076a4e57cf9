"""A real browser for the frame browser's test: Debian's chromium, installed by envs/browser.sh
when missing, driven by Playwright. Where it cannot be installed the test is skipped, unless
XDMAP_REQUIRE_BROWSER is set (.ci/run sets it): then that is a failure."""

from __future__ import annotations

import os
import shutil
import subprocess

import pytest

from tests.conftest import REPO


def chromium() -> str:
    """The path of a chromium executable (installing it if need be)."""
    found = shutil.which("chromium")
    if found:
        return found
    result = subprocess.run(["bash", str(REPO / "envs" / "browser.sh")], capture_output=True, text=True, timeout=900)
    if result.returncode == 0 and result.stdout.strip():
        return result.stdout.strip().splitlines()[-1]
    reason = f"chromium could not be installed (envs/browser.sh: {result.stderr.strip()[-500:]})"
    if os.environ.get("XDMAP_REQUIRE_BROWSER"):
        pytest.fail(reason)
    pytest.skip(reason)
