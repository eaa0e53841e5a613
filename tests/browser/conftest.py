"""Fixtures of the browser tests: one served dashboard and one Chromium per module, sessions per test."""

import pytest

from tests.browser.served import CHROMIUM, CHROMIUM_ARGS, Session, served_app


@pytest.fixture(scope="module")
def server():
    with served_app() as srv:
        yield srv


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture
def session(browser, server):
    made = []

    def open_(query="", ready=True, rendered=True):
        s = Session(browser, server, query, ready, rendered)
        made.append(s)
        return s

    yield open_
    for s in made:
        s.close()
