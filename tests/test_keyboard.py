"""Terminal input as key tokens (``arph.cli.keyboard``): legacy sequences and the kitty keyboard protocol's."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from arph.bench.terminal import PRESS, RELEASE, REPEAT, kitty_key
from arph.cli.keyboard import KeyReader, keys_of

KEYS = st.sampled_from(["\x1b[A", "\x1b[B", "\x1b[C", "\x1b[D", "w", "a", "s", "d", "r", "f", "W"])


def test_terminal_input_becomes_key_tokens():
    assert keys_of("\x1b[A\x1b[B\x1b[C\x1b[DwA \x1bOA\x1b[5~\x1b[6~+-\x03") == [
        "up", "down", "right", "left", "w", "a", "space", "up", "pgup", "pgdn", "+", "-", "q"]  # fmt: skip
    assert keys_of("\x1b[1;5C\x1b[99~x") == ["x"]  # an unknown sequence is dropped whole, not read as letters
    assert keys_of("\x1b") == [] and keys_of("") == []


def test_the_kitty_protocol_gives_each_key_with_its_release():
    assert keys_of("\x1b[A\x1b[1;1:2A\x1b[1;1:3A\x1b[119u\x1b[119;1:2u\x1b[119;1:3u\x1b[5;1:3~") == [
        "up", "up", "~up", "w", "w", "~w", "~pgup"]  # fmt: skip
    assert keys_of("\x1b[99;5u\x1b[61;2u\x1b[32u\x1b[119;65u") == ["q", "=", "space", "w"]  # Ctrl-C, shift, caps lock
    assert keys_of("\x1b[119;3u\x1b[1;5C\x1b[119;0u\x1b[99999999999u\x1b[1;1;1;1u") == []  # Alt, Ctrl, nonsense
    assert keys_of("\x1b[57419u\x1b[57413;1:2u\x1b[57412u\x1b[57422;1:3u") == ["up", "+", "-", "~pgdn"]  # the keypad
    assert keys_of("\x1b[1;1\x1b[A\x1bO\x1b[B") == ["up", "down"]  # a sequence cut short does not eat the next


def test_a_sequence_cut_by_a_read_waits_for_its_end():
    r = KeyReader()
    assert r.feed("w\x1b[1;1:") == ["w"] and r.feed("3A") == ["~up"]
    assert r.feed("\x1b") == [] and r.feed("[C") == ["right"]
    assert r.feed("\x1b[" + "1" * 40) == [] and r.feed("u") == ["u"]  # too long to be a key: dropped


@given(st.text())
def test_any_input_gives_tokens_and_never_raises(text):
    assert all(isinstance(k, str) and k for k in keys_of(text))
    r = KeyReader()
    assert all(isinstance(k, str) for k in r.feed(text) + r.feed(text))


@given(st.lists(st.tuples(KEYS, st.sampled_from([PRESS, REPEAT, RELEASE])), max_size=20), st.data())
def test_kitty_events_read_in_any_pieces_are_the_same_keys(events, data):
    text = "".join(kitty_key(k, e) for k, e in events)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(text)), max_size=5)))
    r = KeyReader()
    pieces = [text[a:b] for a, b in zip([0, *cuts], [*cuts, len(text)], strict=True)]
    assert [k for piece in pieces for k in r.feed(piece)] == keys_of(text) and len(keys_of(text)) == len(events)
