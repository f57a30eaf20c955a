"""The lab report in a real headless browser: Chromium, driven over the DevTools protocol.

Skipped, with the reason, where Chromium or the ``websocket-client`` package is missing
(Debian: ``apt-get install chromium``; ``pip install websocket-client``).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import select
import shutil
import signal
import subprocess
import time
import urllib.request
from pathlib import Path
from typing import Any

import pytest

TIMEOUT = 60.0
IMAGES_JS = (
    "Array.from(document.images).map(i => "
    "[i.getAttribute('src'), i.naturalWidth, i.naturalHeight, i.complete])"
)


@pytest.fixture
def chromium() -> str:
    """The Chromium binary; skips the test where there is none."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    pytest.skip(
        "Chromium not found on PATH (Debian: apt-get install chromium); "
        "the headless-browser check of the lab report is skipped"
    )


@pytest.fixture
def websocket() -> Any:
    """The ``websocket-client`` module; skips the test where it is not installed."""
    return pytest.importorskip(
        "websocket",
        reason="the websocket-client package is not installed (pip install "
        "websocket-client); the headless-browser check is skipped",
    )


def _devtools_port(proc: subprocess.Popen, deadline: float) -> int:
    """Read Chromium's stderr until it prints ``DevTools listening on ws://host:port/...``."""
    seen = []
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stderr], [], [], 0.5)
        if not ready:
            if proc.poll() is not None:
                break
            continue
        line = proc.stderr.readline().decode("utf-8", "replace")
        if not line:
            break
        seen.append(line)
        m = re.search(r"DevTools listening on ws://[^:/]+:(\d+)/", line)
        if m:
            return int(m.group(1))
    raise AssertionError("Chromium did not report its DevTools port:\n" + "".join(seen[-20:]))


class Page:
    """A minimal DevTools client on one page target: commands by id, events kept in order."""

    def __init__(self, ws: Any) -> None:
        self.ws = ws
        self.next_id = 0
        self.events: list[dict[str, Any]] = []

    def _receive(self, deadline: float) -> dict[str, Any]:
        self.ws.settimeout(max(0.1, deadline - time.monotonic()))
        return json.loads(self.ws.recv())

    def send(self, method: str, **params: Any) -> dict[str, Any]:
        """Send one DevTools command and return its result, keeping the events seen."""
        self.next_id += 1
        msg_id = self.next_id
        self.ws.send(json.dumps({"id": msg_id, "method": method, "params": params}))
        deadline = time.monotonic() + TIMEOUT
        while True:
            msg = self._receive(deadline)
            if msg.get("id") == msg_id:
                if "error" in msg:
                    raise AssertionError(f"{method} failed: {msg['error']}")
                return msg.get("result", {})
            if "method" in msg:
                self.events.append(msg)

    def wait_for(self, method: str) -> dict[str, Any]:
        """Wait for the DevTools event ``method`` (or take it from the events seen)."""
        deadline = time.monotonic() + TIMEOUT
        for msg in self.events:
            if msg["method"] == method:
                return msg
        while True:
            msg = self._receive(deadline)
            if "method" in msg:
                self.events.append(msg)
                if msg["method"] == method:
                    return msg


def _errors(events: list[dict[str, Any]]) -> list[str]:
    out = []
    for e in events:
        p = e.get("params", {})
        if e["method"] == "Runtime.exceptionThrown":
            out.append(f"exception: {p.get('exceptionDetails', {}).get('text')}")
        elif e["method"] == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
            out.append(f"log: {p['entry'].get('text')} {p['entry'].get('url', '')}")
        elif e["method"] == "Runtime.consoleAPICalled" and p.get("type") == "error":
            out.append(f"console.error: {p.get('args')}")
    return out


def _stop(proc: subprocess.Popen) -> None:
    """Stop Chromium and its helper processes (its own process group)."""
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
    if proc.stderr is not None:
        proc.stderr.close()


def load_in_chromium(binary: str, websocket: Any, page_path: Path, profile: Path) -> dict[str, Any]:
    """Open ``page_path`` in headless Chromium; return console errors, images and requests."""
    proc = subprocess.Popen(
        [
            binary,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--disable-dev-shm-usage",
            f"--user-data-dir={profile}",
            "--remote-debugging-port=0",
            "about:blank",
        ],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    ws = None
    try:
        deadline = time.monotonic() + TIMEOUT
        port = _devtools_port(proc, deadline)
        targets: list[dict[str, Any]] = []
        while time.monotonic() < deadline and not targets:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as r:
                targets = [t for t in json.load(r) if t.get("type") == "page"]
            if not targets:
                time.sleep(0.2)
        assert targets, "Chromium opened no page target"
        ws = websocket.create_connection(
            targets[0]["webSocketDebuggerUrl"], timeout=TIMEOUT, suppress_origin=True
        )
        page = Page(ws)
        for domain in ("Runtime", "Log", "Page", "Network"):
            page.send(f"{domain}.enable")
        page.send("Page.navigate", url=page_path.resolve().as_uri())
        page.wait_for("Page.loadEventFired")
        result = page.send("Runtime.evaluate", expression=IMAGES_JS, returnByValue=True)
        title = page.send("Runtime.evaluate", expression="document.title", returnByValue=True)
        requests = [
            e["params"]["request"]["url"]
            for e in page.events
            if e["method"] == "Network.requestWillBeSent"
        ]
        return {
            "errors": _errors(page.events),
            "images": result["result"]["value"],
            "title": title["result"]["value"],
            "requests": requests,
        }
    finally:
        if ws is not None:
            ws.close()
        _stop(proc)


def test_report_loads_in_chromium(chromium, websocket, quick_run, tmp_path):
    seen = load_in_chromium(chromium, websocket, quick_run.out / "index.html", tmp_path / "profile")
    assert seen["errors"] == []
    assert "lab report" in seen["title"]
    figures = [f for s in quick_run.results["sections"].values() for f in s["figures"]]
    assert sorted(src for src, *_ in seen["images"]) == sorted(figures)
    for src, width, height, complete in seen["images"]:
        assert complete and width > 0 and height > 0, src
    assert seen["requests"], "the page itself was not requested"
    assert all(url.startswith("file://") for url in seen["requests"]), seen["requests"]
