"""Follow an MCAP file that a logger is still writing, record by record, from its first byte.

A logger writes the magic and the header, then data records as they fill:
chunks (zstd, lz4 or uncompressed; schema, channel and message records inside)
or un-chunked schema, channel and message records, and only at the end the
data-end record, the summary and the footer. At any moment the file may end in
the middle of a record. :class:`McapFollower` parses every complete record
from the bytes read so far and keeps an incomplete one until the rest
arrives: a partial record is never an error and never skipped. A record is
complete when its 9-byte opcode/length prefix and its whole body have
arrived (the MCAP record framing, spec "Records"). The watch ends at the
footer record.

CRCs of chunks are validated as they complete; a damaged chunk is exit 2
naming the file and offset, like ``process``.
"""

from __future__ import annotations

import io
import struct
from collections.abc import Iterable

from pipeline.errors import IngestError
from pipeline.live.growing import GrowingFile

MAGIC = b"\x89MCAP0\r\n"
_PREFIX = 9  # opcode (1 byte) + record length (uint64 little endian)
#: a record length above this is a damaged length field, not a record still being written
MAX_RECORD_BYTES = 1 << 32
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_FOOTER, _OP_DATA_END = 3, 4, 5, 6, 2, 15


class McapFollower:
    """Complete records of a growing MCAP file, as they arrive.

    Parameters
    ----------
    path : path
        The MCAP file being written.
    topics : iterable of str
        The topics whose messages :meth:`poll` returns (others are skipped
        after parsing their framing).
    file : GrowingFile, optional
        What to read (default: ``GrowingFile(path)``; ``--replay`` passes a
        :class:`~pipeline.live.replay.PacedFile`).

    Attributes
    ----------
    ended : bool
        The footer has been read: the file is finished.
    channels : dict
        Channel id -> ``mcap.records.Channel`` seen so far (a topic may appear late).
    schemas : dict
        Schema id -> ``mcap.records.Schema`` seen so far.
    """

    def __init__(self, path, topics: Iterable[str], file=None) -> None:
        self.file = file if file is not None else GrowingFile(path)
        self.path = path
        self.topics = set(topics)
        self.channels: dict[int, object] = {}
        self.schemas: dict[int, object] = {}
        self.ended = False
        self.data_ended = False
        self.bytes_parsed = 0  # file offset up to which every record is complete
        self._buf = bytearray()
        self._magic_ok = False

    def close(self) -> None:
        self.file.close()

    def poll(self) -> list[tuple[object, object]]:
        """``(channel, message)`` of the wanted topics completed since the last call.

        Raises
        ------
        IngestError
            Not an MCAP file, a damaged record, or the file was truncated or replaced.
        """
        new = self.file.read_new()
        if new:
            self._buf += new
        out: list[tuple[object, object]] = []
        if not self._magic_ok:
            if len(self._buf) < len(MAGIC):
                if self._buf and not MAGIC.startswith(bytes(self._buf)):
                    raise IngestError(f"{self.path}: not an MCAP file (bad magic bytes)")
                return out
            if bytes(self._buf[: len(MAGIC)]) != MAGIC:
                raise IngestError(f"{self.path}: not an MCAP file (bad magic bytes)")
            self._consume(len(MAGIC))
            self._magic_ok = True
        pos = 0
        buf = self._buf
        while not self.ended and len(buf) - pos >= _PREFIX:
            opcode = buf[pos]
            (length,) = struct.unpack_from("<Q", buf, pos + 1)
            if length > MAX_RECORD_BYTES:
                raise IngestError(
                    f"{self.path}: corrupt MCAP: record at offset {self.bytes_parsed + pos} "
                    f"claims {length} bytes"
                )
            end = pos + _PREFIX + length
            if end > len(buf):
                break  # the rest of this record is still being written
            body = memoryview(buf)[pos + _PREFIX : end]
            try:
                self._record(opcode, body, out, self.bytes_parsed + pos)
            finally:
                body.release()
            pos = end
        self._consume(pos)
        return out

    def _consume(self, n: int) -> None:
        if n:
            del self._buf[:n]
            self.bytes_parsed += n

    def _record(self, opcode: int, body: memoryview, out: list, offset: int) -> None:
        from mcap.data_stream import ReadDataStream
        from mcap.records import Channel, Chunk, Message, Schema

        if opcode == _OP_FOOTER:
            self.ended = True
            return
        if opcode == _OP_DATA_END:
            self.data_ended = True  # the summary follows: its copies of records are not data
            return
        if self.data_ended or opcode not in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK):
            return
        stream = ReadDataStream(io.BytesIO(body))
        try:
            if opcode == _OP_CHUNK:
                self._chunk(Chunk.read(stream), out)
            elif opcode == _OP_MESSAGE:
                self._message(Message.read(stream, len(body)), out)
            elif opcode == _OP_CHANNEL:
                self._channel(Channel.read(stream))
            else:
                self._schema(Schema.read(stream))
        except IngestError:
            raise
        except Exception as exc:  # the mcap parsers' and decompressors' errors vary
            what = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            raise IngestError(
                f"{self.path}: corrupt MCAP: record at offset {offset}: {' '.join(what.split())}"
            ) from None

    def _chunk(self, chunk, out: list) -> None:
        from mcap.records import Channel, Message, Schema
        from mcap.stream_reader import breakup_chunk

        for rec in breakup_chunk(chunk, validate_crc=True):
            if isinstance(rec, Message):
                self._message(rec, out)
            elif isinstance(rec, Channel):
                self._channel(rec)
            elif isinstance(rec, Schema):
                self._schema(rec)

    def _schema(self, schema) -> None:
        self.schemas[schema.id] = schema

    def _channel(self, channel) -> None:
        self.channels[channel.id] = channel

    def _message(self, message, out: list) -> None:
        channel = self.channels.get(message.channel_id)
        if channel is None:
            raise IngestError(
                f"{self.path}: corrupt MCAP: message on channel id {message.channel_id} "
                "before that channel's record"
            )
        if channel.topic in self.topics:
            out.append((channel, message))

    def schema_of(self, channel) -> object | None:
        """The schema record of ``channel`` (None for schemaless channels)."""
        return self.schemas.get(channel.schema_id) if channel.schema_id else None
