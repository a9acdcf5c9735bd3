"""The messages of some channels of an MCAP file with a summary, by its chunk index.

mcap-python's SeekingReader.iter_messages builds a record object for every record of every
chunk it reads and drops those of the other topics afterwards: for the one topic of the
reference sortie's bag (27 MB, 18 topics) a plot reads, it built 371 189 records for its
50 771 messages. Here a chunk's records are walked with struct over the decompressed bytes
and only the wanted channels' messages become Message records: bag_reader's
iter_raw_messages reads that topic in 0.63 s against the library's 2.04 s, and all topics
in 1.77 s against 3.99 s (benchmarks/bench_recorder.py, its reader rows).
The chunk records and the summary are still mcap's (mcap.records.Chunk, Summary).
"""

from __future__ import annotations

from collections.abc import Container, Iterator
import heapq
import io
import struct
from typing import IO

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, ChunkIndex, Message, Schema
from mcap.stream_reader import get_chunk_data_stream
from mcap.summary import Summary

_RECORD_HEADER = struct.Struct('<BQ')          # opcode, content length
_MESSAGE_HEADER = struct.Struct('<HIQQ')       # channel id, sequence, log and publish time
_RECORD_HEADER_SIZE = _RECORD_HEADER.size


def _decompressed(chunk: Chunk) -> bytes:
    """The chunk's records, decompressed by mcap's own chunk reader."""
    records, size = get_chunk_data_stream(chunk)
    return records.read(size)


def _chunk_messages(stream: IO[bytes], index: ChunkIndex, channel_ids: Container[int],
                    start: int | None, end: int | None) -> list[Message]:
    """The wanted channels' messages of one chunk in [start, end) ns, in file order."""
    stream.seek(index.chunk_start_offset + _RECORD_HEADER_SIZE, io.SEEK_SET)
    data = _decompressed(Chunk.read(ReadDataStream(stream)))
    found = []
    offset, size = 0, len(data)
    message_opcode = Opcode.MESSAGE
    read_record, read_message = _RECORD_HEADER.unpack_from, _MESSAGE_HEADER.unpack_from
    while offset < size:
        opcode, length = read_record(data, offset)
        body = offset + _RECORD_HEADER_SIZE
        offset = body + length
        if opcode != message_opcode:
            continue
        channel_id, sequence, log_time, publish_time = read_message(data, body)
        if channel_id not in channel_ids or (start is not None and log_time < start) or (
                end is not None and log_time >= end):
            continue
        found.append(Message(channel_id=channel_id, sequence=sequence, log_time=log_time,
                             publish_time=publish_time,
                             data=data[body + _MESSAGE_HEADER.size:offset]))
    return found


def indexed_messages(stream: IO[bytes], summary: Summary, topics: Container[str] | None,
                     ordered: bool = True, start: int | None = None, end: int | None = None
                     ) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """(schema, channel, message) of the topics (None: all) logged in [start, end) ns: in
    log time order (ties in file order), reading each chunk only when the next message may
    be in it; not ordered: in file order."""
    channel_ids = {channel_id for channel_id, channel in summary.channels.items()
                   if topics is None or channel.topic in topics}
    chunks = [index for index in summary.chunk_indexes
              if (start is None or index.message_end_time >= start)
              and (end is None or index.message_start_time < end)
              and (not index.message_index_offsets
                   or not channel_ids.isdisjoint(index.message_index_offsets))]

    def record(message: Message) -> tuple[Schema | None, Channel, Message]:
        channel = summary.channels[message.channel_id]
        return summary.schemas.get(channel.schema_id), channel, message

    if not ordered:
        for index in sorted(chunks, key=lambda item: item.chunk_start_offset):
            for message in _chunk_messages(stream, index, channel_ids, start, end):
                yield record(message)
        return
    chunks.sort(key=lambda item: (item.message_start_time, item.chunk_start_offset))
    pending: list[tuple[int, int, int, Message]] = []   # log time, chunk, position in it
    next_chunk = 0
    while next_chunk < len(chunks) or pending:
        if next_chunk < len(chunks) and (
                not pending or chunks[next_chunk].message_start_time <= pending[0][0]):
            index = chunks[next_chunk]
            for position, message in enumerate(
                    _chunk_messages(stream, index, channel_ids, start, end)):
                heapq.heappush(pending, (message.log_time, index.chunk_start_offset,
                                         position, message))
            next_chunk += 1
        else:
            yield record(heapq.heappop(pending)[3])
