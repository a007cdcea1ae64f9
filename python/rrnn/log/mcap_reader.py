"""A verifying MCAP reader: the file parsed and every byte checked in one linear pass.

https://mcap.dev/spec : magic, records (opcode u8, length u64, body), data section ending in
DataEnd (CRC of every byte before it), summary section, Footer (CRC of the summary through the
footer's offsets), magic. Every byte of a log written by `rrnn.log.write` is covered by some CRC
or structure check, so damage anywhere is an error (LogError naming the byte), never a
different number.

Why not the `mcap` package's reader: on the 40 s square's log (`rrnn simulate --path square
--orders 5`, 81 000 messages) its CRC-validating StreamReader took 1.08 s against 0.13 s here in
one run of benchmarks/log_speed.py on a loaded machine (0.95 s more, beyond the 0.3 s the project
allows for it), because it builds a Python object per message, where this reader locates a
chunk's messages through its message index in a few numpy operations. It also checks neither
the summary's CRC nor an attachment's own. The tests compare what both read from the same files.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from rrnn.log.format import LogError

_MAGIC = b"\x89MCAP0\r\n"
_HEADER, _FOOTER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_MESSAGE_INDEX, _ATTACHMENT, _METADATA, _DATA_END = 0x07, 0x09, 0x0C, 0x0F
#: Record header (opcode u8, length u64) and message header (channel u16, sequence u32,
#: log_time u64, publish_time u64) before a message's payload.
_RECORD_HEAD, _MESSAGE_HEAD = 9, 22
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")


class _Damaged(Exception):
    """Internal: a structural error inside a record body, with the offset of the field."""


class McapFile:
    """An MCAP file parsed and verified in one linear pass."""

    def __init__(self, data: bytes, where: str):
        self.where = where
        self.metadata: dict = {}
        self.attachments: dict = {}
        self.channels: dict = {}  # id -> topic
        # channel id -> its messages in file order: payloads (bytes) and _Run's
        self._messages: dict = {}
        size = len(data)
        if size == 0:
            raise LogError(
                f"{where} is empty (0 bytes): no log was written to it, or it was "
                "truncated to nothing"
            )
        if size < 8 and _MAGIC.startswith(data):
            raise LogError(f"{where} is truncated at byte {size}: it ends inside the MCAP magic")
        if data[:8] != _MAGIC:
            # Tell a damaged log (its closing magic or header record still there, or a magic
            # off by a byte or two) from a file that never was MCAP.
            near = len(data) >= 8 and sum(a != b for a, b in zip(data[:8], _MAGIC)) <= 2
            if near or data[-8:] == _MAGIC or (len(data) > 8 and data[8] == _HEADER):
                raise LogError(f"{where} is damaged: its first 8 bytes are not the MCAP magic")
            raise LogError(
                f"{where} is not an rrnn MCAP log: it is not an MCAP file (it does "
                "not start with the MCAP magic bytes)"
            )
        pos, in_data, summary_start = 8, True, None
        while True:
            if pos + 9 > size:
                raise LogError(
                    f"{where} is truncated at byte {size}: it ends inside the "
                    f"record header at byte {pos}, before the MCAP footer"
                )
            opcode = data[pos]
            length = _U64.unpack_from(data, pos + 1)[0]
            body, end = pos + 9, pos + 9 + length
            if end > size:
                raise LogError(
                    f"{where} is truncated or damaged: the record at byte {pos} "
                    f"(opcode 0x{opcode:02x}) declares {length} bytes, but the file "
                    f"ends at byte {size}"
                )
            try:
                if opcode == _HEADER and pos != 8:
                    raise _Damaged(f"a second header record at byte {pos}")
                if opcode == _FOOTER:
                    self._footer(data, pos, body, end, summary_start)
                    return
                if in_data:
                    if opcode == _DATA_END:
                        self._data_end(data, pos, body, end)
                        in_data, summary_start = False, end
                    elif opcode == _CHUNK:
                        self._chunk(data, pos, body, end)
                    elif opcode in (_SCHEMA, _CHANNEL, _MESSAGE):
                        self._record(opcode, data, body, end)
                    elif opcode == _ATTACHMENT:
                        self._attachment(data, pos, body, end)
                    elif opcode == _METADATA:
                        name, p = _string(data, body, end)
                        self.metadata[name], _ = _map(data, p, end)
            except _Damaged as exc:
                raise LogError(f"{where} is damaged: {exc}") from None
            except (struct.error, UnicodeDecodeError, IndexError) as exc:
                raise LogError(
                    f"{where} is damaged: the record at byte {pos} (opcode "
                    f"0x{opcode:02x}) cannot be parsed: {exc}"
                ) from None
            pos = end

    def messages_of(self, topic: str) -> list:
        """The payloads (bytes) of `topic`'s messages, in file order."""
        out = []
        for item in self._items_of(topic):
            out += item.payloads() if isinstance(item, _Run) else [item]
        return out

    def sizes_of(self, topic: str) -> np.ndarray:
        """The payload size (bytes) of each of `topic`'s messages, in file order."""
        parts = [
            item.lengths
            if isinstance(item, _Run)
            else np.fromiter(map(len, item), np.int64, len(item))
            for item in self._pieces_of(topic)
        ]
        return np.concatenate(parts).astype(np.int64) if parts else np.zeros(0, np.int64)

    def rows_of(self, topic: str, size: int) -> np.ndarray:
        """`topic`'s payloads as one (messages, size) uint8 array; every one must have `size`
        bytes (sizes_of tells which do not)."""
        parts = [
            item.rows(size)
            if isinstance(item, _Run)
            else np.frombuffer(b"".join(item), np.uint8).reshape(-1, size)
            for item in self._pieces_of(topic)
        ]
        return np.concatenate(parts) if parts else np.zeros((0, size), np.uint8)

    def _pieces_of(self, topic: str) -> list:
        """`topic`'s messages as _Run's and lists of consecutive payloads (bytes)."""
        pieces = []
        for item in self._items_of(topic):
            if isinstance(item, _Run):
                pieces.append(item)
            elif pieces and isinstance(pieces[-1], list):
                pieces[-1].append(item)
            else:
                pieces.append([item])
        return pieces

    def _items_of(self, topic: str) -> list:
        out = []
        for cid, name in self.channels.items():
            if name == topic:
                out += self._messages.get(cid, [])
        return out

    def _footer(self, data, pos, body, end, summary_start):
        if end - body != 20:
            raise _Damaged(f"the footer at byte {pos} has {end - body} bytes, not 20")
        start, _, crc = struct.unpack_from("<QQI", data, body)
        if summary_start is None:
            raise _Damaged(f"the footer at byte {pos} comes before the data section's end record")
        expected_start = summary_start if summary_start < pos else 0
        if start != expected_start:
            raise _Damaged(
                f"the footer at byte {pos} places the summary at byte {start}, but it "
                f"starts at byte {expected_start}"
            )
        if crc:
            first = start if start else pos
            computed = zlib.crc32(data[first : body + 16])
            if computed != crc:
                raise _Damaged(
                    f"the summary section (bytes {first}–{pos + 9 + 16}) fails its "
                    f"CRC (stored {crc:#010x}, computed {computed:#010x})"
                )
        if data[end:] != _MAGIC:
            if len(data) - end < 8 and _MAGIC.startswith(data[end:]):
                raise LogError(
                    f"{self.where} is truncated at byte {len(data)}: the closing "
                    "MCAP magic is incomplete"
                )
            raise _Damaged(
                f"the file does not end with the MCAP magic after the footer at byte {pos}"
            )

    def _data_end(self, data, pos, body, end):
        if end - body < 4:
            raise _Damaged(f"the data-end record at byte {pos} is too short")
        crc = _U32.unpack_from(data, body)[0]
        if crc:
            computed = zlib.crc32(memoryview(data)[:pos])
            if computed != crc:
                raise _Damaged(
                    f"the data section (bytes 0–{pos}) fails its CRC (stored "
                    f"{crc:#010x}, computed {computed:#010x})"
                )

    def _chunk(self, data, pos, body, end):
        uncompressed_size, crc = struct.unpack_from("<QI", data, body + 16)
        compression, p = _string(data, body + 28, end)
        size = _U64.unpack_from(data, p)[0]
        if p + 8 + size != end:
            raise _Damaged(
                f"the chunk at byte {pos} declares {size} bytes of records, which do "
                "not fill the chunk"
            )
        compressed = data[p + 8 : end]
        try:
            if compression == "":
                records = compressed
            elif compression == "zstd":
                import zstandard

                records = zstandard.ZstdDecompressor().decompress(
                    compressed, max_output_size=uncompressed_size
                )
            elif compression == "lz4":
                import lz4.frame

                records = lz4.frame.decompress(compressed)
            else:
                raise _Damaged(f"the chunk at byte {pos} has unknown compression {compression!r}")
        except _Damaged:
            raise
        except Exception as exc:  # zstd / lz4 errors have no common base class
            raise _Damaged(
                f"the chunk at byte {pos} fails to decompress ({compression}): {exc}"
            ) from None
        if len(records) != uncompressed_size:
            raise _Damaged(
                f"the chunk at byte {pos} decompresses to {len(records)} bytes, not "
                f"the {uncompressed_size} it declares"
            )
        if crc:
            computed = zlib.crc32(records)
            if computed != crc:
                raise _Damaged(
                    f"the chunk at byte {pos} fails its CRC (stored {crc:#010x}, "
                    f"computed {computed:#010x})"
                )
        elif compression:
            # Our writer always stores chunk CRCs; without one a damaged chunk could decode.
            raise _Damaged(f"the chunk at byte {pos} has no CRC")
        if not self._indexed_chunk_records(records, _message_indexes(data, end)):
            self._chunk_records(records, pos)

    def _indexed_chunk_records(self, records: bytes, indexes: list) -> bool:
        """The chunk's messages located through the message-index records that follow the
        chunk, in a few array operations instead of one Python step per message (0.1 s of the
        40 s square's 84 000). Only if the chunk parses to exactly what `_chunk_records` would
        find: every indexed offset a message record on the indexed channel, those records and
        the others between them (parsed one by one; a message among them is not allowed)
        tiling the chunk from its first byte to its last, every message after its channel's
        definition. Returns False, with nothing recorded, for anything else: a chunk without an
        index, a stale, partial or edited index, or a damaged chunk, which `_chunk_records`
        then reads (or names the damage of) as before."""
        if not indexes:
            return False
        n = len(records)
        cids = np.concatenate([np.full(len(e), cid, np.int64) for cid, e in indexes])
        offsets = np.concatenate([e["offset"] for _, e in indexes])
        if not offsets.size or int(offsets.max()) > n - _RECORD_HEAD - _MESSAGE_HEAD:
            return False
        order = np.argsort(offsets, kind="stable")
        offsets, cids = offsets[order].astype(np.int64), cids[order]
        if np.any(np.diff(offsets) <= 0):
            return False
        buffer = np.frombuffer(records, np.uint8)
        heads = sliding_window_view(buffer, _RECORD_HEAD + 2)[offsets]
        lengths = heads[:, 1:9].copy().view("<u8")[:, 0]
        channel = heads[:, 9:11].copy().view("<u2")[:, 0]
        if (
            np.any(heads[:, 0] != _MESSAGE)
            or np.any(channel != cids)
            or np.any(lengths < _MESSAGE_HEAD)
            or np.any(lengths > n)
        ):
            return False
        ends = offsets + _RECORD_HEAD + lengths.astype(np.int64)
        starts_after = np.append(offsets[1:], n)
        if np.any(ends > starts_after):
            return False
        # The other records: before the first message and wherever a message does not end
        # where the next one starts.
        gaps = [(0, int(offsets[0]))] + [
            (int(a), int(b))
            for a, b in zip(ends[ends < starts_after], starts_after[ends < starts_after])
        ]
        defined = {cid: -1 for cid in self.channels}  # channel id -> offset of its definition
        channel_records = []
        for a, b in gaps:
            p = a
            while p < b:
                if p + _RECORD_HEAD > b:
                    return False
                end = p + _RECORD_HEAD + _U64.unpack_from(records, p + 1)[0]
                if end > b or records[p] == _MESSAGE:
                    return False
                if records[p] == _CHANNEL:
                    channel_records.append((p, end))
                    defined.setdefault(_U16.unpack_from(records, p + _RECORD_HEAD)[0], p)
                p = end
        first = {}  # channel id -> offset of its first message
        for cid, entries in indexes:
            first[cid] = min(first.get(cid, n), int(entries["offset"].min(initial=n)))
        if any(cid not in defined or defined[cid] > offset for cid, offset in first.items()):
            return False
        try:
            topics = [
                (
                    _U16.unpack_from(records, p + _RECORD_HEAD)[0],
                    _string(records, p + _RECORD_HEAD + 4, end)[0],
                )
                for p, end in channel_records
            ]
        except (_Damaged, struct.error, UnicodeDecodeError):
            return False
        self.channels.update(topics)
        payload_starts = offsets + _RECORD_HEAD + _MESSAGE_HEAD
        payload_lengths = ends - payload_starts
        for cid in first:
            mine = cids == cid
            if not mine.any():
                continue
            self._messages.setdefault(cid, []).append(
                _Run(records, payload_starts[mine], payload_lengths[mine])
            )
        return True

    def _chunk_records(self, records: bytes, chunk_pos: int):
        p, n = 0, len(records)
        messages = self._messages
        unpack_u64 = _U64.unpack_from
        unpack_u16 = _U16.unpack_from
        while p < n:
            if p + 9 > n:
                raise _Damaged(f"the chunk at byte {chunk_pos} ends inside a record header")
            opcode = records[p]
            end = p + 9 + unpack_u64(records, p + 1)[0]
            if end > n:
                raise _Damaged(f"a record in the chunk at byte {chunk_pos} runs past the chunk")
            if opcode == _MESSAGE:
                cid = unpack_u16(records, p + 9)[0]
                bucket = messages.get(cid)
                if bucket is None:
                    if cid not in self.channels:
                        raise _Damaged(
                            f"a message in the chunk at byte {chunk_pos} is on "
                            f"channel {cid}, which is not defined before it"
                        )
                    bucket = messages[cid] = []
                bucket.append(records[p + 31 : end])
            elif opcode in (_SCHEMA, _CHANNEL):
                self._record(opcode, records, p + 9, end)
            p = end

    def _record(self, opcode, data, body, end):
        if opcode == _CHANNEL:
            cid = _U16.unpack_from(data, body)[0]
            topic, _ = _string(data, body + 4, end)
            self.channels[cid] = topic
        elif opcode == _MESSAGE:
            cid = _U16.unpack_from(data, body)[0]
            if cid not in self.channels:
                raise _Damaged(f"a message at byte {body - 9} is on undefined channel {cid}")
            self._messages.setdefault(cid, []).append(data[body + 22 : end])

    def _attachment(self, data, pos, body, end):
        p = body + 16
        name, p = _string(data, p, end)
        _, p = _string(data, p, end)
        size = _U64.unpack_from(data, p)[0]
        content = p + 8
        if content + size + 4 != end:
            raise _Damaged(
                f"the attachment at byte {pos} declares {size} bytes, which do not fill the record"
            )
        crc = _U32.unpack_from(data, content + size)[0]
        if crc:
            computed = zlib.crc32(memoryview(data)[body : content + size])
            if computed != crc:
                raise _Damaged(
                    f"attachment {name!r} at byte {pos} fails its CRC (stored "
                    f"{crc:#010x}, computed {computed:#010x})"
                )
        self.attachments[name] = data[content : content + size]


class _Run:
    """Consecutive messages of one channel inside a chunk: payload offsets and lengths (bytes)
    into the chunk's records."""

    def __init__(self, records: bytes, starts: np.ndarray, lengths: np.ndarray):
        self.records, self.starts, self.lengths = records, starts, lengths

    def payloads(self) -> list:
        records = self.records
        return [records[a : a + n] for a, n in zip(self.starts.tolist(), self.lengths.tolist())]

    def rows(self, size: int) -> np.ndarray:
        """(messages, size) uint8, the payloads side by side; each one has `size` bytes."""
        if not len(self.starts):
            return np.zeros((0, size), np.uint8)
        window = sliding_window_view(np.frombuffer(self.records, np.uint8), size)
        return window[self.starts]


_INDEX_ENTRY = np.dtype([("log_time", "<u8"), ("offset", "<u8")])


def _message_indexes(data: bytes, p: int) -> list:
    """The message-index records (channel id, entries) at `p` and right after it, where a
    writer puts those of the chunk before them; [] if there are none or one is malformed (the
    data-section CRC and the chunk's own parse catch damage, this is only a short cut)."""
    out, size = [], len(data)
    while p + _RECORD_HEAD + 6 <= size and data[p] == _MESSAGE_INDEX:
        end = p + _RECORD_HEAD + _U64.unpack_from(data, p + 1)[0]
        length = _U32.unpack_from(data, p + _RECORD_HEAD + 2)[0]
        if end > size or p + _RECORD_HEAD + 6 + length != end or length % _INDEX_ENTRY.itemsize:
            return []
        out.append(
            (
                _U16.unpack_from(data, p + _RECORD_HEAD)[0],
                np.frombuffer(
                    data, _INDEX_ENTRY, length // _INDEX_ENTRY.itemsize, p + _RECORD_HEAD + 6
                ),
            )
        )
        p = end
    return out


def _string(data, p: int, end: int):
    size = _U32.unpack_from(data, p)[0]
    if p + 4 + size > end:
        raise _Damaged(f"a string at byte {p} runs past its record")
    return bytes(data[p + 4 : p + 4 + size]).decode(), p + 4 + size


def _map(data, p: int, end: int):
    size = _U32.unpack_from(data, p)[0]
    stop = p + 4 + size
    if stop > end:
        raise _Damaged(f"a map at byte {p} runs past its record")
    out, p = {}, p + 4
    while p < stop:
        key, p = _string(data, p, stop)
        value, p = _string(data, p, stop)
        out[key] = value
    return out, stop
