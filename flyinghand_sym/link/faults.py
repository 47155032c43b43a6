"""Faults on the link's wire: a frame corrupted as a noisy serial bridge corrupts it (the tests' fuzzing and
the processor-in-the-loop's corrupted bursts use the same corruptions)."""

from __future__ import annotations

CORRUPTIONS = ("flip", "truncate", "insert", "random")


def corrupt(frame: bytes, rng, kind: str) -> bytes:
    """A frame's body (no delimiter) corrupted by kind: 1 to 3 bit flips ("flip"), cut short ("truncate"),
    1 to 3 bytes inserted ("insert"), or replaced by random bytes ("random"); never containing 0x00.

    Parameters
    ----------
    frame : bytes
        A valid frame with its 0x00 delimiter.
    rng : numpy.random.Generator
        The random source.
    kind : {"flip", "truncate", "insert", "random"}
        The corruption.

    Returns
    -------
    bytes
        The corrupted body, without a delimiter.
    """
    body = bytearray(frame[:-1])
    if kind == "flip":   # 1 to 3 distinct bits
        for bit in rng.choice(8 * len(body), int(rng.integers(1, 4)), replace=False):
            body[bit // 8] ^= 1 << (bit % 8)
    elif kind == "truncate":
        body = body[:int(rng.integers(0, len(body)))]
    elif kind == "insert":
        i = int(rng.integers(0, len(body) + 1))
        body[i:i] = bytes(int(x) for x in rng.integers(1, 256, int(rng.integers(1, 4))))
    elif kind == "random":
        body = bytearray(int(x) for x in rng.integers(1, 256, int(rng.integers(1, 100))))
    return bytes(b for b in body if b != 0)   # a 0x00 inside would end the frame: the rest is its own frame
