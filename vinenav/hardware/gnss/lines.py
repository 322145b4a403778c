"""Receiver bytes in any chunks -> complete text lines, as the service and ``--check`` read them."""

from __future__ import annotations

MAX_LINE = 1024  # bytes; a longer "line" is garbage (or a binary log): dropped and counted


class LineSplitter:
    """Bytes in any chunks -> complete text lines; over-long lines and undecodable bytes are counted.

    An over-long line is dropped whole: its bytes are skipped up to the next newline, so the line
    after it arrives intact.
    """

    def __init__(self, max_line: int = MAX_LINE):
        self.buf = bytearray()
        self.max_line = max_line
        self.dropped = 0
        self._skipping = False

    def feed(self, data: bytes) -> list[str]:
        self.buf += data
        out = []
        while True:
            i = self.buf.find(b"\n")
            if i < 0:
                if len(self.buf) > self.max_line:  # no end in sight: drop it, and the rest of it when it comes
                    self.buf.clear()
                    if not self._skipping:
                        self.dropped += 1
                    self._skipping = True
                return out
            raw = bytes(self.buf[:i]).rstrip(b"\r")
            del self.buf[: i + 1]
            if self._skipping:
                self._skipping = False
                continue
            if len(raw) > self.max_line:
                self.dropped += 1
                continue
            if raw:
                out.append(raw.decode("ascii", "replace"))
