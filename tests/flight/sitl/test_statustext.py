"""STATUSTEXT chunking against the MAVLink 2 rules (common.xml: id, chunk_seq, null = last chunk)."""
import pytest

from flight.sitl.statustext import MAX_CHUNKS, TEXT_BYTES, chunks, next_id


def reassemble(parts: list[tuple[bytes, int, int]]) -> str:
    """What a receiver following the spec rebuilds: chunks in order until one holds a null byte."""
    out = b""
    for i, (data, text_id, seq) in enumerate(parts):
        assert seq == i and len(data) <= TEXT_BYTES
        out += data
        if len(data) < TEXT_BYTES:  # the 50-byte field is null-padded: this was the last chunk
            assert i == len(parts) - 1, "a short chunk before the end would cut the text"
            return out.decode("utf-8")
    raise AssertionError("no chunk ends the text")


def test_a_short_text_is_one_message_with_id_0():
    assert chunks("armed", 7) == [(b"armed", 0, 0)]
    assert chunks("x" * 50, 7) == [(b"x" * 50, 0, 0)]  # id 0 says "the only chunk": no end marker


@pytest.mark.parametrize("n_bytes", [51, 99, 100, 101, 150, 777])
def test_long_texts_are_chunked_and_come_back_whole(n_bytes):
    text = "".join(chr(ord("a") + i % 26) for i in range(n_bytes))
    parts = chunks(text, 42)
    assert {text_id for _, text_id, _ in parts} == {42}
    assert all(len(data) == TEXT_BYTES for data, _, _ in parts[:-1])
    assert reassemble(parts) == text
    # A multiple of 50 bytes ends with an empty chunk (a full chunk has no null byte).
    assert len(parts) == n_bytes // TEXT_BYTES + 1


def test_a_multibyte_character_across_the_cut_survives_the_join():
    text = "x" * 49 + "≥ 0 is required"  # '≥' is 3 bytes: it straddles bytes 49..51
    parts = chunks(text, 1)
    assert len(parts[0][0]) == TEXT_BYTES
    assert reassemble(parts) == text


def test_very_long_texts_are_cut_to_the_chunk_limit():
    parts = chunks("y" * 20_000, 5)
    assert len(parts) == MAX_CHUNKS and parts[-1][2] == MAX_CHUNKS - 1
    assert reassemble(parts) == "y" * ((MAX_CHUNKS - 1) * TEXT_BYTES)


def test_ids_skip_zero_and_bad_ids_are_refused():
    assert next_id(0) == 1 and next_id(1) == 2 and next_id(0xFFFF) == 1
    with pytest.raises(ValueError, match="1..65535"):
        chunks("x" * 60, 0)
