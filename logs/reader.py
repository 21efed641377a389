"""Reading a mission log back with the ``mcap`` library's stream reader, whole or cut short.

``read_log(path)`` reads the file front to back (``mcap.stream_reader.StreamReader``, chunk and
data CRCs checked), so the same code reads a finished log and one whose writer was killed: a
killed log has no summary or footer, and ends with complete chunks, perhaps followed by a
partial one. Reading stops at the first record that cannot be read; what came before it is
returned, with ``complete`` False and ``error`` saying where and why. A file that is not MCAP
at all raises ``LogError``.
"""
from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import EndOfFile
from mcap.records import Channel, Footer, Header, Message, Metadata
from mcap.stream_reader import StreamReader

RECORD_SIZE_LIMIT_BYTES = 1 << 30
"""A record longer than this is taken as corruption (the writer's chunks are a few MB)."""


class LogError(ValueError):
    """The file cannot be read as an MCAP log at all."""


@dataclass
class LogContents:
    """What could be read of a log."""

    path: Path
    library: str = ""
    """The Header's library string (the writer)."""
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    """Messages read, by topic, for every channel seen (0 for a channel with none)."""
    messages: dict[str, list[tuple[int, dict]]] = field(default_factory=dict)
    """(log_time_ns, decoded JSON) of each message on the topics asked for, in file order."""
    complete: bool = False
    """The footer was reached: the file was closed properly."""
    error: str | None = None
    """Why reading stopped before the footer (None when complete)."""


def read_log(path: str | Path, topics: Iterable[str] = ("/policy/step",)) -> LogContents:
    """Read ``path``; JSON-decode the messages on ``topics`` (others are only counted)."""
    path = Path(path)
    out = LogContents(path=path, messages={t: [] for t in topics})
    channels: dict[int, Channel] = {}
    with open(path, "rb") as f:
        reader = StreamReader(f, validate_crcs=True, record_size_limit=RECORD_SIZE_LIMIT_BYTES)
        try:
            for record in reader.records:
                if isinstance(record, Header):
                    out.library = record.library
                elif isinstance(record, Metadata):
                    out.metadata[record.name] = dict(record.metadata)
                elif isinstance(record, Channel):
                    channels[record.id] = record
                    out.counts.setdefault(record.topic, 0)
                elif isinstance(record, Message):
                    _add_message(out, channels, record)
                elif isinstance(record, Footer):
                    out.complete = True
        except Exception as exc:       # any damage: a cut-off record, a bad CRC, garbage bytes
            if not out.library and not out.counts:
                raise LogError(f"{path} is not a readable MCAP file ({_describe(exc)})") from exc
            out.error = (f"cut short at byte {f.tell()}: read up to its last whole record"
                         if isinstance(exc, EndOfFile) else f"unreadable after byte {f.tell()}: {_describe(exc)}")
    if not out.complete and out.error is None:
        out.error = "no footer: the file ends without the summary a closed log has"
    return out


def _add_message(out: LogContents, channels: dict[int, Channel], record: Message) -> None:
    channel = channels.get(record.channel_id)
    if channel is None:
        raise LogError(f"message on unknown channel id {record.channel_id}")
    out.counts[channel.topic] += 1
    if channel.topic in out.messages:
        try:
            value = json.loads(record.data)
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise LogError(f"a {channel.topic} message is not JSON ({exc})") from exc
        out.messages[channel.topic].append((record.log_time, value))


def _describe(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__
