"""Terminal input as key tokens, for ``arph teleop`` and a dashboard's drive mode: pure, no terminal.

Legacy input (letters, arrows' and page keys' escape sequences) and the kitty keyboard protocol's, which a
program asks for (``KEY_EVENTS``, given back with ``KEY_EVENTS_OFF``) and a terminal that speaks it (kitty,
WezTerm, foot, Ghostty, ...) answers with every key as an escape code and its event: press, repeat, release.
Escape sequences are read by ECMA-48's byte classes (parameters, then one final byte), so one cut short by
another is dropped without eating it, and ``KeyReader`` joins one that a read cut in two.
"""

from __future__ import annotations

RELEASED = "~"  # a key's release is its token after this ("~up")
# The kitty keyboard protocol, pushed on entry and popped on exit: escape codes for every key (1 | 8) with
# their event types (2: press, repeat, release).  A terminal that does not speak it ignores both.
KEY_EVENTS, KEY_EVENTS_OFF = "\x1b[>11u", "\x1b[<u"
ARROWS = {"A": "up", "B": "down", "C": "right", "D": "left"}
TILDE_KEYS = {"5": "pgup", "6": "pgdn"}
NAMED_CODES = {  # and the keypad's keys (the protocol's codes from 57399 on) as the keys they copy
    32: "space", 13: "enter", 9: "tab", 27: "esc", 127: "backspace",
    57412: "-", 57413: "+", 57415: "=", 57417: "left", 57418: "right", 57419: "up", 57420: "down",
    57421: "pgup", 57422: "pgdn",
}  # fmt: skip
SHIFT, CTRL, LOCKS = 1, 4, 64 | 128  # modifier bits (caps and num lock change no key here)
RELEASE_EVENT = 3


def keys_of(data: str) -> list[str]:
    """Terminal input as key tokens: an arrow's escape sequence is one token ("up"), a letter its lower case,
    Ctrl-C ``q``; a release reported by the kitty protocol the key's token after ``RELEASED``; an escape
    sequence nobody knows (or a key with Ctrl, Alt or Super held) is dropped whole, not read as letters."""
    return _tokens(data)[0]


class KeyReader:
    """``keys_of`` over a stream read in pieces: an escape sequence cut by a read waits for its end (a short
    one only: anything longer than ``PENDING`` is nobody's key)."""

    PENDING = 32

    def __init__(self) -> None:
        self.rest = ""

    def feed(self, data: str) -> list[str]:
        tokens, rest = _tokens(self.rest + data)
        self.rest = rest if len(rest) <= self.PENDING else ""
        return tokens


def _tokens(data: str) -> tuple[list[str], str]:
    """The tokens of ``data``, and an escape sequence left unfinished at its end."""
    out, i = [], 0
    while i < len(data):
        c = data[i]
        if c == "\x1b":
            j = i + 1
            if j == len(data):
                return out, data[i:]
            intro = data[j]
            if intro in "[O":
                j += 1
                while intro == "[" and j < len(data) and " " <= data[j] <= "?":  # parameter bytes
                    j += 1
                if j == len(data):
                    return out, data[i:]
                if "@" <= data[j] <= "~":  # the final byte
                    token = _escape(intro, data[i + 2 : j], data[j])
                    if token is not None:
                        out.append(token)
                    j += 1
            i = j  # a sequence cut short (by another escape, say) is dropped, what cut it is read
            continue
        out.append("q" if c == "\x03" else "space" if c == " " else c.lower())
        i += 1
    return out, ""


def _escape(intro: str, params: str, final: str) -> str | None:
    """One ``ESC [ params final`` (or ``ESC O final``) as a token: legacy arrows and page keys, and the kitty
    protocol's ``CSI code ; modifiers : event u`` and its arrows and page keys with modifiers and events."""
    fields = params.split(";")
    code, _, _ = fields[0].partition(":")
    mods_text, _, event_text = (fields[1] if len(fields) > 1 else "").partition(":")
    n, mods, event = _number(code), _number(mods_text or "1"), _number(event_text or "1")
    if (code and n is None) or mods is None or event is None or len(fields) > 3:
        return None
    mods -= 1
    if intro == "O":
        name = ARROWS.get(final) if params == "" else None
    elif final in ARROWS and code in ("", "1"):
        name = ARROWS[final]
    elif final == "~":
        name = TILDE_KEYS.get(code)
    elif final == "u" and n is not None:
        name = NAMED_CODES.get(n) or (chr(n).lower() if 33 <= n < 0x110000 and chr(n).isprintable() else None)
    else:
        name = None
    held = mods & ~(SHIFT | LOCKS)
    if name == "c" and held == CTRL:
        name, held = "q", 0  # Ctrl-C, which the protocol reports as a key instead of interrupting
    if name is None or held:
        return None
    return RELEASED + name if event == RELEASE_EVENT else name


def _number(text: str) -> int | None:
    """A short run of ASCII digits as its number (None otherwise: no other digits, nothing long)."""
    return int(text) if 0 < len(text) <= 9 and all("0" <= ch <= "9" for ch in text) else None
