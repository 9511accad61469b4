"""Pipeline stages on threads: read ahead of the frame loop, and run calls behind it.

The frame loop (`loop.track_stream`) stays one loop on the caller's thread; these are the
producers and consumers around it. OpenCV (decoding, encoding, resizing, drawing) and
onnxruntime release the GIL, so on two cores decoding, embedding and video writing overlap
with tracking. Both keep order, bound their queues (a few frames of memory), and hand every
exception raised on their thread, KeyboardInterrupt included, back to the loop's thread, where
it is raised as it was (an InputError stays the one-line InputError the CLI reports).
Their threads are daemons and are always joined by `close` / `finish`; they run in a copy of
the context that made them, so that their warnings count as that run's (summary.json).
"""

from __future__ import annotations

import contextvars
import functools
import queue
import threading
from collections.abc import Callable, Iterable, Iterator
from typing import Any, Generic, TypeVar

T = TypeVar("T")

DEPTH = 3  # items a stage may hold: enough to smooth uneven frames, little memory at 4K
_POLL = 0.05  # seconds: how often a blocked producer looks whether it was told to stop

_ITEM, _END, _ERROR = "item", "end", "error"


class ReadAhead(Iterator[T], Generic[T]):
    """Iterates `items` on a background thread, at most `depth` items ahead of the consumer.

    Items come out in order; an exception raised while producing them is raised by the `next`
    call that reaches it (after the items before it). `close()` stops the thread and joins it
    (an item being produced, e.g. a frame being decoded, is finished first), then closes
    `items` if it is a generator, so that the resource it reads can be released safely after.
    """

    def __init__(
        self, items: Iterable[T], depth: int = DEPTH, name: str = "croptrack-read-ahead"
    ) -> None:
        if depth < 1:
            raise ValueError(f"depth must be >= 1, got {depth}")
        self._items = iter(items)
        self._queue: queue.Queue[tuple[str, Any]] = queue.Queue(maxsize=depth)
        self._stop = threading.Event()
        self._done = False
        self._thread = _thread(self._produce, name)
        self._thread.start()

    def _produce(self) -> None:
        try:
            for item in self._items:
                if not self._put((_ITEM, item)):
                    return
            self._put((_END, None))
        except BaseException as exc:  # handed to the consumer, raised there
            self._put((_ERROR, exc))

    def _put(self, entry: tuple[str, Any]) -> bool:
        """Queue `entry`, waiting for room; False when told to stop meanwhile."""
        while not self._stop.is_set():
            try:
                self._queue.put(entry, timeout=_POLL)
                return True
            except queue.Full:
                continue
        return False

    def __iter__(self) -> ReadAhead[T]:
        return self

    def __next__(self) -> T:
        if self._done:
            raise StopIteration
        kind, value = self._queue.get()
        if kind == _ITEM:
            return value
        self._done = True
        if kind == _ERROR:
            raise value
        raise StopIteration

    def close(self) -> None:
        """Stop producing and wait for the thread; idempotent."""
        self._done = True
        self._stop.set()
        if self._thread is not threading.current_thread():
            self._thread.join()
        close = getattr(self._items, "close", None)
        if callable(close) and not self._thread.is_alive():
            close()

    def __enter__(self) -> ReadAhead[T]:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Behind:
    """Runs calls in order on one background thread, at most `depth` of them waiting.

    `submit` blocks while `depth` calls wait (the loop never runs far ahead of the writer).
    The first exception a call raises is kept; later calls are skipped, and the exception is
    raised by the next `submit`, or else by `finish`, once. A Ctrl-C while `submit` or `finish`
    waits is held until the call is queued / the queue has drained (a bounded wait), so that a
    stopped run has written every frame it handed over, then raised.
    """

    def __init__(self, depth: int = DEPTH, name: str = "croptrack-behind") -> None:
        if depth < 1:
            raise ValueError(f"depth must be >= 1, got {depth}")
        self._queue: queue.Queue[Callable[[], Any] | None] = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None
        self._raised = False
        self._finished = False
        self._thread = _thread(self._consume, name)
        self._thread.start()

    def _consume(self) -> None:
        while (call := self._queue.get()) is not None:
            if self._error is None:
                try:
                    call()
                except BaseException as exc:  # raised on the loop's thread by submit/finish
                    self._error = exc

    def _raise_error(self) -> None:
        if self._error is not None and not self._raised:
            self._raised = True
            raise self._error

    def submit(self, func: Callable[..., Any], *args: Any) -> None:
        """Queue `func(*args)`; raises the error of an earlier call instead, if there was one."""
        if self._finished:
            raise RuntimeError("submit after finish")
        self._raise_error()
        _hold_ctrl_c(self._queue.put, _Once(functools.partial(func, *args)))

    def finish(self) -> None:
        """Run every queued call, stop the thread, then raise a call's error not raised yet."""
        if not self._finished:
            self._finished = True
            _hold_ctrl_c(self._queue.put, None)
            _hold_ctrl_c(self._thread.join)
        self._raise_error()


def _thread(target: Callable[[], None], name: str) -> threading.Thread:
    """A daemon thread running `target` in a copy of this thread's context (the run's)."""
    context = contextvars.copy_context()
    return threading.Thread(target=context.run, args=(target,), name=name, daemon=True)


class _Once:
    """A call that runs at most once: a put retried after Ctrl-C cannot write a frame twice."""

    __slots__ = ("call", "done")

    def __init__(self, call: Callable[[], Any]) -> None:
        self.call, self.done = call, False

    def __call__(self) -> None:
        if not self.done:
            self.done = True
            self.call()


def _hold_ctrl_c(wait: Callable[..., Any], *args: Any) -> None:
    """`wait(*args)` to the end even if Ctrl-C lands meanwhile; then raise KeyboardInterrupt."""
    stopped = False
    while True:
        try:
            wait(*args)
            break
        except KeyboardInterrupt:
            stopped = True
    if stopped:
        raise KeyboardInterrupt
