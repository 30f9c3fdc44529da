"""Fixtures of the browser suite: one JupyterLab server and one headless Chromium per run.

The suite runs on its own, ``python -m pytest tests/browser`` (``.ci/run`` does), because it
takes minutes; the ordinary test run skips it and says so. Without Debian's ``chromium`` and
``chromium-driver`` it is skipped with that reason.
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import pytest

from lab_ui import Lab, missing_browser, start_chromium

HERE = Path(__file__).resolve().parent


def _asked_for(config) -> bool:
    """True if the command line named this folder (or a file in it)."""
    for arg in config.args:
        path = Path(arg.split("::")[0]).resolve()
        if path == HERE or HERE in path.parents:
            return True
    return False


def pytest_collection_modifyitems(config, items):
    mine = [it for it in items if HERE in Path(str(it.fspath)).resolve().parents]
    if not mine:
        return
    reason = missing_browser()
    if reason is None and not _asked_for(config):
        reason = "the browser suite runs on its own: python -m pytest tests/browser"
    if reason is not None:
        for it in mine:
            it.add_marker(pytest.mark.skip(reason=reason))


@pytest.fixture(scope="session")
def scratch():
    with tempfile.TemporaryDirectory(prefix="rdkit-dance-browser-") as tmp:
        yield Path(tmp)


@pytest.fixture(scope="session")
def lab(scratch):
    server = Lab(scratch)
    yield server
    server.close()


@pytest.fixture(scope="session")
def driver(scratch, lab):
    d = start_chromium(scratch)
    yield d
    d.quit()


def pytest_terminal_summary(terminalreporter):
    try:
        from test_lessons import FIGURES
    except ImportError:
        return
    if FIGURES:
        terminalreporter.section("browser figures (docs/animation.md)")
        for lesson, figs in FIGURES.items():
            line = ", ".join(f"{k} {v}" for k, v in figs.items())
            terminalreporter.write_line(f"{lesson}: {line}")
