"""Progress on stderr for work that runs longer than a couple of seconds.

Loops over known work use tqdm directly. :func:`busy` covers one long call
into the engine, which releases the GIL while it runs: a background thread
shows the elapsed time. Both appear only on a terminal and only after
``DELAY_S``, so scripts and short runs print nothing extra.
"""

from __future__ import annotations

import contextlib
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

__all__ = ["DELAY_S", "busy", "interruptible"]

T = TypeVar("T")

DELAY_S = 2.0
"""Seconds before a progress display appears."""


@contextlib.contextmanager
def busy(description: str) -> Iterator[None]:
    """An elapsed-time display on stderr while the body runs (on a terminal)."""
    if not sys.stderr.isatty():
        yield
        return
    from tqdm import tqdm

    bar = tqdm(desc=description, bar_format="{desc}: {elapsed}", file=sys.stderr, delay=DELAY_S)
    done = threading.Event()

    def tick() -> None:
        while not done.wait(0.5):
            bar.refresh()

    thread = threading.Thread(target=tick, daemon=True)
    thread.start()
    try:
        yield
    finally:
        done.set()
        thread.join()
        bar.close()


def interruptible(function: Callable[..., T], *args: Any, **kwargs: Any) -> T:
    """``function(*args, **kwargs)`` in a worker thread, the main thread
    waiting in short steps, so that Ctrl-C stops the command at once even
    while a long engine call (which releases the GIL) runs; the worker is a
    daemon thread and ends with the process."""
    outcome: dict[str, Any] = {}

    def work() -> None:
        try:
            outcome["value"] = function(*args, **kwargs)
        except BaseException as exc:  # noqa: BLE001 - re-raised in the caller's thread
            outcome["error"] = exc

    thread = threading.Thread(target=work, daemon=True)
    thread.start()
    while thread.is_alive():
        thread.join(0.1)
    if "error" in outcome:
        raise outcome["error"]
    return outcome["value"]
