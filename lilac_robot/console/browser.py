"""Headless Chromium for the console's browser tests and `lilac bench console`: Debian's
/usr/bin/chromium driven by the pip playwright client (the dev extra; playwright's own browser
download does not work offline), on loopback only, with a fresh profile folder each time."""

from __future__ import annotations

import socket
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterator

from lilac_robot.errors import UserInputError

if TYPE_CHECKING:
    from playwright.sync_api import ViewportSize

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
)  # fmt: skip
VIEWPORT: ViewportSize = {"width": 1024, "height": 640}  # software WebGL: its cost grows with the pixels


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


@contextmanager
def chromium_page(url: str, init_script: str | None = None) -> Iterator[Any]:
    """A page of a fresh headless Chromium (own user-data folder) at `url`, with the console's
    client script running; `init_script` runs in the page before any of its own; closed afterwards."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        raise UserInputError("the browser needs the playwright client; install lilac-robot[dev] (scripts/setup.sh does)") from None
    if not CHROMIUM.exists():
        raise UserInputError(f"no Chromium at {CHROMIUM}; install Debian's chromium package (scripts/setup.sh does)")
    with sync_playwright() as playwright, tempfile.TemporaryDirectory(prefix="lilac-chromium-") as profile:
        context = playwright.chromium.launch_persistent_context(
            profile, executable_path=str(CHROMIUM), args=list(CHROMIUM_ARGS), headless=True, viewport=VIEWPORT
        )
        try:
            page = context.pages[0] if context.pages else context.new_page()
            page.set_default_timeout(60_000)
            if init_script is not None:
                page.add_init_script(init_script)
            page.goto(url)
            page.wait_for_function("() => window.lilacConsole !== undefined && document.getElementById('lilac-pad') !== null")
            yield page
        finally:
            context.close()


def field(page: Any, label: str) -> Any:
    """The input of the viser GUI element labelled `label` (viser's labels name no input)."""
    return page.locator(f"xpath=//label[normalize-space()='{label}']/ancestor::*[.//input][1]//input")


def say(page: Any, text: str) -> None:
    """Type `text` into the utterance box and press Enter with the keyboard, as a person would
    (focus, then key events: no waiting for the busy page's layout to settle first). The page's
    script sends the box's text with the Enter as one message (`client.js`), so the Enter may
    follow the text at once."""
    field(page, "utterance").focus()
    page.keyboard.insert_text(text)
    page.keyboard.press("Enter")
