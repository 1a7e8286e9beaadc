"""An ``arph`` command (``teleop``, ``dash``) in a pseudo-terminal, for tests and benchmarks: keys typed as a person (or a terminal's key
repeat) types them, what it draws read and kept.  ``Terminal(..., kitty=True)`` answers as a terminal that speaks
the kitty keyboard protocol (kitty, WezTerm, foot, Ghostty): once the command has asked for key events, a held
key is its press, repeat events and its release."""

from __future__ import annotations

import fcntl
import os
import pty
import re
import struct
import subprocess
import sys
import termios
import threading
import time

RIGHT, LEFT, UP, DOWN = "\x1b[C", "\x1b[D", "\x1b[A", "\x1b[B"
REPEAT_S = 0.03  # a terminal's key repeat
PRESS, REPEAT, RELEASE = 1, 2, 3  # the kitty protocol's key events
EVENT_TYPES, ALL_KEYS = 2, 8  # its flags: report press/repeat/release; report text keys as escape codes too
PUSH, POP = re.compile(rb"\x1b\[>(\d*)u"), re.compile(rb"\x1b\[<\d*u")


class Terminal:
    """``arph ARGS`` with a pseudo-terminal as its stdin and stdout; what it draws is read and kept."""

    def __init__(self, *args: str, kitty: bool = False):
        master, slave = pty.openpty()
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 140, 0, 0))
        env = os.environ | {"TERM": "xterm-256color", "COLUMNS": "140", "LINES": "40"}
        self.proc = subprocess.Popen([sys.executable, "-m", "arph.cli.app", *args], stdin=slave,
                                     stdout=slave, stderr=slave, env=env, start_new_session=True)  # fmt: skip
        os.close(slave)
        self.master, self.screen, self._lock, self.kitty = master, bytearray(), threading.Lock(), kitty
        self._reader = threading.Thread(target=self._drain, daemon=True)
        self._reader.start()

    def _drain(self) -> None:
        while True:
            try:
                data = os.read(self.master, 4096)
            except OSError:
                return
            if not data:
                return
            with self._lock:
                self.screen += data

    def text(self) -> str:
        with self._lock:
            return self.screen.decode(errors="replace")

    def type(self, keys: str) -> None:
        os.write(self.master, keys.encode())

    @property
    def key_flags(self) -> int:
        """The kitty keyboard flags the command has pushed and not popped (0: none, or not a ``kitty`` terminal)."""
        with self._lock:
            screen = bytes(self.screen)
        pushed, popped = list(PUSH.finditer(screen)), list(POP.finditer(screen))
        if not self.kitty or not pushed or (popped and popped[-1].start() > pushed[-1].start()):
            return 0
        return int(pushed[-1].group(1) or 0)

    def hold(self, key: str, seconds: float, repeat_s: float = REPEAT_S) -> float:
        """``key`` repeated as a terminal repeats a held key, then released where the terminal reports it; the
        time of the last key event (the release, or the last repeat)."""
        flags = self.key_flags
        events = bool(flags & EVENT_TYPES) and (key.startswith("\x1b[") or bool(flags & ALL_KEYS))
        end = time.monotonic() + seconds
        self.type(kitty_key(key, PRESS) if events else key)
        while True:
            last = time.monotonic()
            time.sleep(repeat_s)
            if time.monotonic() >= end:
                if not events:
                    return last
                self.type(kitty_key(key, RELEASE))
                return time.monotonic()
            self.type(kitty_key(key, REPEAT) if events else key)

    def close(self) -> int | None:
        if self.proc.poll() is None:
            self.type("q")
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        os.close(self.master)
        return self.proc.returncode


def kitty_key(key: str, event: int) -> str:
    """A key (a letter, or an arrow's legacy sequence) as the kitty protocol reports its ``event``."""
    if key.startswith("\x1b["):
        return key if event == PRESS else f"\x1b[1;1:{event}{key[-1]}"
    return f"\x1b[{ord(key.lower())};{2 if key.isupper() else 1}:{event}u"
