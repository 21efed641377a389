"""STATUSTEXT chunking, as MAVLink 2 specifies it (common.xml, message 253).

The ``text`` field holds 50 bytes of UTF-8. A longer text is sent as several STATUSTEXT messages
that share one non-zero ``id`` and count ``chunk_seq`` up from 0; a receiver takes a chunk with a
null byte in its text (one shorter than 50 bytes) as the last one. A text that fits in one message
goes out alone with ``id`` 0 ("the only chunk; emit it at once"). Every chunk but the last is
exactly 50 bytes; a chunked text whose length is an exact multiple of 50 bytes is followed by one
empty chunk, so that a receiver always sees the end. The cut falls at 50 bytes even inside a
multi-byte character (a shorter chunk would read as the last one): join the bytes, then decode.
"""
from __future__ import annotations

TEXT_BYTES = 50
"""Size of STATUSTEXT's ``text`` field."""
MAX_CHUNKS = 256
"""``chunk_seq`` is a uint8: a longer text is cut to 255 chunks of 50 bytes (and the end marker)."""


def chunks(text: str, text_id: int) -> list[tuple[bytes, int, int]]:
    """``(text bytes, id, chunk_seq)`` for each STATUSTEXT that carries ``text``.

    ``text_id`` (1..65535) is used only when the text needs more than one message.
    """
    if not 1 <= text_id <= 0xFFFF:
        raise ValueError(f"STATUSTEXT id must be 1..65535 for a chunked text, got {text_id}")
    data = text.encode("utf-8")
    if len(data) <= TEXT_BYTES:
        return [(data, 0, 0)]
    data = data[:(MAX_CHUNKS - 1) * TEXT_BYTES]  # room for the end marker below, if needed
    pieces = [data[i:i + TEXT_BYTES] for i in range(0, len(data), TEXT_BYTES)]
    if len(pieces[-1]) == TEXT_BYTES:
        pieces.append(b"")  # a full chunk has no null byte: an empty one ends the text
    return [(piece, text_id, seq) for seq, piece in enumerate(pieces)]


def next_id(text_id: int) -> int:
    """The id after ``text_id``, wrapping within 1..65535 (0 is reserved for single chunks)."""
    return text_id % 0xFFFF + 1
