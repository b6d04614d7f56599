"""One headless Chromium for many page checks, driven over the DevTools protocol on a pipe.

Starting Chromium costs about 0.7 s of wall time and as much CPU per launch, and the browser
tests used to start one per page (``--dump-dom`` / ``--screenshot``). :class:`Browser` starts
it once (``--remote-debugging-pipe``: commands on its fd 3, replies on its fd 4, each a JSON
message ended by a NUL byte; no websocket, standard library only) and loads every page fresh,
as ``--headless --virtual-time-budget`` does (``components/headless/command_handler/
headless_command.js``): a new browser context and tab, navigate, wait for the load event,
then let the page's timers run for the virtual-time budget, then read the page, close the tab.
A new tab and context per check, not a hash change on an open page: each ``page#fragment`` is
a fresh document whose scripts all run, with no storage or cache shared with the previous one.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

DUMP_DOM = (
    "(document.doctype ? new XMLSerializer().serializeToString(document.doctype) + '\\n' : '')"
    " + document.documentElement.outerHTML"
)
"""What ``--dump-dom`` prints (the doctype, then the ``<html>`` element)."""


def _above_nine(fd: int) -> int:
    """``fd`` moved to a descriptor number above 9 (the original is closed)."""
    moved = fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10)
    os.close(fd)
    return moved


class Browser:
    """A headless Chromium process; :meth:`dump_dom` and :meth:`screenshot` load a page each.

    Every wait has a timeout (``timeout`` s) and raises :class:`RuntimeError` naming the URL
    and what was awaited, with the end of Chromium's stderr (kept in ``workdir``).
    """

    def __init__(self, binary: str, workdir: Path, *flags: str, timeout: float = 60.0) -> None:
        workdir.mkdir(parents=True, exist_ok=True)
        self.workdir, self.timeout = workdir, timeout
        self._stderr = workdir / "chromium-stderr.txt"
        commands, self._out = os.pipe()  # we write, Chromium reads on its fd 3
        self._in, replies = os.pipe()  # Chromium writes on its fd 4, we read
        # above 9, so that moving them onto 3 and 4 cannot overwrite or close one of them
        commands, replies = (_above_nine(fd) for fd in (commands, replies))

        # Chromium wants the pipe on exactly fds 3 and 4, and ``pass_fds`` keeps a descriptor's
        # number: bash (dash takes one-digit fds only) moves them there and becomes Chromium.
        # (A preexec_fn would run Python in the child of a process with threads: not safe.)
        move = f'exec "$@" 3<&{commands} 4>&{replies} {commands}<&- {replies}>&-'
        try:
            with open(self._stderr, "wb") as stderr:
                self.process = subprocess.Popen(
                    ["bash", "-c", move, "bash", binary, "--headless", "--remote-debugging-pipe"]
                    + [*flags, "about:blank"],
                    stdin=subprocess.DEVNULL,
                    stdout=subprocess.DEVNULL,
                    stderr=stderr,
                    pass_fds=(commands, replies),
                )
        except BaseException:
            for fd in (self._out, self._in):
                os.close(fd)
            raise
        finally:
            os.close(commands)
            os.close(replies)
        self._next_id = 0
        self._messages: list[dict[str, Any]] = []
        self._closed = False
        self._arrived = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True, name="chromium-cdp")
        self._reader.start()

    def _read(self) -> None:
        """Collect Chromium's messages until its end of the pipe closes."""
        buffer = b""
        try:
            while chunk := os.read(self._in, 1 << 16):
                *messages, buffer = (buffer + chunk).split(b"\0")
                with self._arrived:
                    self._messages += [json.loads(message) for message in messages]
                    self._arrived.notify_all()
        finally:
            with self._arrived:
                self._closed = True
                self._arrived.notify_all()

    def _take(self, match: Callable[[dict[str, Any]], bool], what: str) -> dict[str, Any]:
        """Remove and return the first message that ``match``es; wait at most ``timeout``."""
        deadline = time.monotonic() + self.timeout
        with self._arrived:
            while True:
                for k, message in enumerate(self._messages):
                    if match(message):
                        return self._messages.pop(k)
                left = deadline - time.monotonic()
                if self._closed or left <= 0:
                    why = "Chromium exited" if self._closed else f"no reply in {self.timeout} s"
                    raise RuntimeError(f"{why} waiting for {what}\n{self.stderr_tail()}")
                self._arrived.wait(left)

    def stderr_tail(self) -> str:
        """The end of what Chromium wrote to its stderr."""
        return "stderr: " + self._stderr.read_text(errors="replace")[-2000:]

    def call(
        self, method: str, params: dict | None = None, session: str | None = None, url: str = ""
    ) -> dict:
        """Send a command (to the tab ``session``, showing ``url``) and return its result."""
        self._next_id += 1
        message = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = session
        try:
            os.write(self._out, json.dumps(message).encode() + b"\0")  # small: one write
        except OSError as error:  # BrokenPipeError: Chromium has gone
            tail = self.stderr_tail()
            raise RuntimeError(f"cannot send {method} {url}: {error}\n{tail}") from error
        reply = self._take(lambda m: m.get("id") == message["id"], f"the reply to {method} {url}")
        if "error" in reply:
            raise RuntimeError(f"{method} {url} {params}: {reply['error']}")
        return reply["result"]

    def event(self, method: str, session: str, what: str, **params: Any) -> dict:
        """Wait for event ``method`` of the tab ``session`` whose params include ``params``."""
        return self._take(
            lambda m: (
                m.get("method") == method
                and m.get("sessionId") == session
                and params.items() <= m["params"].items()
            ),
            f"{method} of {what}",
        )

    @contextmanager
    def page(
        self, url: str, size: tuple[int, int] | None = None, budget_ms: int = 5000
    ) -> Iterator[Callable[..., dict]]:
        """A fresh tab showing ``url`` after load and ``budget_ms`` of virtual time; yields a
        function that sends a command to the tab. ``size``: the viewport (width, height)."""
        context = self.call("Target.createBrowserContext", url=url)["browserContextId"]
        blank = {"url": "about:blank", "browserContextId": context}
        target = self.call("Target.createTarget", blank, url=url)
        attached = self.call("Target.attachToTarget", {**target, "flatten": True}, url=url)
        session = attached["sessionId"]

        def send(method: str, params: dict | None = None) -> dict:
            return self.call(method, params, session, url)

        try:
            send("Page.enable")
            send("Page.setLifecycleEventsEnabled", {"enabled": True})
            if size:
                metrics = {"width": size[0], "height": size[1], "deviceScaleFactor": 1}
                send("Emulation.setDeviceMetricsOverride", {**metrics, "mobile": False})
            frame = send("Page.navigate", {"url": url})
            if "errorText" in frame:
                raise RuntimeError(f"cannot open {url}: {frame['errorText']}")
            loaded = {"frameId": frame["frameId"], "loaderId": frame["loaderId"], "name": "load"}
            self.event("Page.lifecycleEvent", session, f"{url} (load)", **loaded)
            policy = {"policy": "pauseIfNetworkFetchesPending", "budget": budget_ms}
            send(
                "Emulation.setVirtualTimePolicy",
                {**policy, "maxVirtualTimeTaskStarvationCount": 9999},
            )
            self.event("Emulation.virtualTimeBudgetExpired", session, f"{url} (scripts' timers)")
            yield send
        except BaseException:
            with suppress(RuntimeError):  # the first error is the one to see, not the clean-up's
                self._close_page(target, context, url)
            raise
        self._close_page(target, context, url)

    def _close_page(self, target: dict, context: str, url: str) -> None:
        """Close the tab and its browser context, and drop the events left of them."""
        self.call("Target.closeTarget", target, url=url)
        self.call("Target.disposeBrowserContext", {"browserContextId": context}, url=url)
        with self._arrived:  # no command is in flight: what is left are events
            self._messages.clear()

    def dump_dom(self, url: str, size: tuple[int, int] | None = None) -> str:
        """The page's DOM after its scripts ran, as ``--dump-dom`` prints it."""
        with self.page(url, size) as send:
            done = send("Runtime.evaluate", {"expression": DUMP_DOM})
        if "exceptionDetails" in done:
            raise RuntimeError(f"cannot read the DOM of {url}: {done['exceptionDetails']}")
        return done["result"]["value"]

    def screenshot(self, url: str, size: tuple[int, int]) -> bytes:
        """A PNG of the page's viewport of ``size`` (width, height), as ``--screenshot`` takes."""
        with self.page(url, size) as send:
            return base64.b64decode(send("Page.captureScreenshot", {"format": "png"})["data"])

    def close(self) -> None:
        """Ask Chromium to quit (``Browser.close``), else terminate it, else kill it."""
        with suppress(RuntimeError):  # (it may have gone already)
            self.call("Browser.close")
        for stop in (self.process.terminate, self.process.kill, None):
            try:
                self.process.wait(timeout=10)
                break
            except subprocess.TimeoutExpired:
                if stop:
                    stop()
        os.close(self._out)
        self._reader.join(timeout=10)  # it ends when Chromium's end of the pipe closes
        if not self._reader.is_alive():
            os.close(self._in)

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()
