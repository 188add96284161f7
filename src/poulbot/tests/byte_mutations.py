"""Byte-level mutations for the fuzz suites: a valid input with a few bits flipped, bytes inserted or deleted, or
cut short, as a noisy serial line or a damaged file gives them."""
from __future__ import annotations

from hypothesis import strategies as st

KINDS = ("flip", "insert", "delete", "cut")


def mutate(data: bytes, edits) -> bytes:
    """`data` after each (kind, position, value) edit in turn; positions wrap round the current length."""
    out = bytearray(data)
    for kind, position, value in edits:
        i = position % (len(out) + 1)
        if kind == "flip" and out:
            out[i % len(out)] ^= 1 << (value % 8)
        elif kind == "insert":
            out[i:i] = bytes([value])
        elif kind == "delete" and out:
            del out[i % len(out)]
        elif kind == "cut":
            out = out[:i]
    return bytes(out)


def edits(max_size: int = 6):
    """Lists of (kind, position, value) edits for `mutate`."""
    return st.lists(st.tuples(st.sampled_from(KINDS), st.integers(0, 10_000), st.integers(0, 255)),
                    max_size=max_size)
