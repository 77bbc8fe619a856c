"""
``neurodyn-nav bag-reindex DIR``: make a bag whole again, as ``ros2 bag reindex`` does.

A recorder killed with SIGKILL (out of memory, a power cut, a supervisor) leaves its bag folder
without ``metadata.yaml``, and its storage file unfinished: an MCAP file without its summary and
footer (what ``record`` had flushed, then maybe a record the kill cut off), or an SQLite 3
database with the transaction that was open at the kill in its journal. This command rebuilds
the bag from its storage file alone:

- **MCAP**: the file is read record by record from its start (every record's length checked
  against the file, every chunk's content against its own length, CRC when it has one) up to
  the end of the data or the last whole record. A finished file is kept as it is. An unfinished
  one is written again, with every message of its whole records, by rosbags' writer, into a new
  file that then replaces it (``os.replace``: the old file stays until the new one is complete).
- **SQLite 3**: the database is opened for writing, so that SQLite rolls back the transaction a
  kill left open (those messages had not been committed), and checked (``PRAGMA quick_check``).

Then ``metadata.yaml`` (rosbag2 version 9, as ``record`` writes it) is written from what the
storage file holds: topics, types, offered QoS, counts, times, and the custom data (the run's
parameters) that ``record`` stored in the file when it started
(:data:`neurodyn_nav.bag.durable.CUSTOM_DATA_RECORD`). Reads and writes with rosbags; never
imports rclpy (runs without ROS, like ``bag-report``).
"""

import argparse
import dataclasses
import os
import pathlib
import shutil
import sqlite3
import struct
import sys
import time
from typing import Iterator, Sequence

from neurodyn_nav.bag import common, durable
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer, WriterError
from rosbags.rosbag2 import storage_mcap
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.typesys import get_types_from_msg
import yaml

MAGIC = common.MCAP_MAGIC
_HEADER, _FOOTER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_METADATA, _DATA_END = 0x0C, 0x0F
_PREFIX = struct.Struct('<BQ')  # opcode, record length
_U16, _U32, _U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')
_MESSAGE_HEAD = struct.Struct('<HIQQ')  # channel, sequence, log time, publish time
_CHUNK_HEAD = struct.Struct('<QQQI')  # start, end, uncompressed size, uncompressed CRC
_NO_MESSAGES = 2**63 - 1  # rosbags' start time of a bag without messages


class _Corrupt(Exception):
    """A record whose content does not fit its length."""


class _Body:
    """Read the fields of one record's body, each within its bounds."""

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.at = 0

    def take(self, size: int) -> bytes:
        if size < 0 or self.at + size > len(self.data):
            raise _Corrupt(f'a field of {size} bytes runs past its record')
        piece = self.data[self.at:self.at + size]
        self.at += size
        return piece

    def u16(self) -> int:
        return _U16.unpack(self.take(2))[0]

    def u32(self) -> int:
        return _U32.unpack(self.take(4))[0]

    def u64(self) -> int:
        return _U64.unpack(self.take(8))[0]

    def text(self) -> str:
        try:
            return self.take(self.u32()).decode()
        except UnicodeDecodeError as error:
            raise _Corrupt(f'a string is not UTF-8 ({error})') from None

    def mapping(self) -> dict:
        entries = _Body(self.take(self.u32()))
        values = {}
        while entries.at < len(entries.data):
            key = entries.text()
            values[key] = entries.text()
        return values


@dataclasses.dataclass
class _Schema:
    name: str
    encoding: str
    data: str


@dataclasses.dataclass
class _Channel:
    topic: str
    schema_id: int
    encoding: str
    metadata: dict


class McapScan:
    """
    One pass over an MCAP file from its start, as far as its records are whole.

    :meth:`messages` yields ``(channel id, log time, raw data)``; meanwhile the scan collects the
    schemas, channels and metadata records, and at the end tells whether the data section was
    complete (``complete``), where the last whole record ended (``end``), and what it skipped.
    """

    def __init__(self, path: pathlib.Path) -> None:
        """Prepare the scan of ``path`` (nothing is read yet)."""
        self.path = path
        self.size = path.stat().st_size
        self.schemas = {}
        self.channels = {}
        self.metadata = {}  # name -> {key: value}, the later record of a name wins
        self.complete = False  # the data section ended with its DataEnd record
        self.end = 0
        self.chunks = 0
        self.corrupt_chunks = 0
        self.orphans = 0  # messages of a channel the file never defined

    def messages(self) -> Iterator[tuple[int, int, bytes]]:
        """
        Yield every message of the whole records, in file order.

        :raises common.BagError: if the file is not MCAP.
        """
        if self.size < len(MAGIC):
            raise common.BagError(f'{self.path} is empty ({self.size} bytes): its recorder was '
                                  'killed before it wrote anything, nothing to recover')
        with self.path.open('rb') as stream:
            if stream.read(len(MAGIC)) != MAGIC:
                raise common.BagError(f'{self.path} is not an MCAP file (no MCAP magic at its '
                                      'start)')
            self.end = len(MAGIC)
            while True:
                prefix = stream.read(_PREFIX.size)
                if len(prefix) < _PREFIX.size:
                    return
                opcode, length = _PREFIX.unpack(prefix)
                if self.end + _PREFIX.size + length > self.size:
                    return  # cut off by the kill
                body = stream.read(length)
                if len(body) < length:
                    return
                self.end += _PREFIX.size + length
                if opcode == _DATA_END:
                    self.complete = True
                    return
                if opcode == _FOOTER:  # a footer without DataEnd: nothing more to read
                    return
                if opcode == _CHUNK:
                    self.chunks += 1
                    try:
                        records = list(self._chunk_records(body))
                    except (_Corrupt, ReaderError, struct.error):
                        self.corrupt_chunks += 1
                        continue
                    for inner_opcode, inner in records:
                        yield from self._record(inner_opcode, inner)
                else:
                    try:
                        yield from self._record(opcode, body)
                    except (_Corrupt, struct.error):
                        continue

    def _chunk_records(self, body: bytes) -> Iterator[tuple[int, bytes]]:
        """Yield the records of a chunk; raise :class:`_Corrupt` if any does not fit."""
        head = _Body(body)
        _, _, size, crc = _CHUNK_HEAD.unpack(head.take(_CHUNK_HEAD.size))
        compression = head.text()
        data = head.take(head.u64())
        data = storage_mcap.decompress(data, compression, size, crc)
        at = 0
        while at < len(data):
            if at + _PREFIX.size > len(data):
                raise _Corrupt('a record header runs past its chunk')
            opcode, length = _PREFIX.unpack_from(data, at)
            if opcode == 0 or at + _PREFIX.size + length > len(data):
                raise _Corrupt('a record of the chunk does not fit in it')
            yield opcode, data[at + _PREFIX.size:at + _PREFIX.size + length]
            at += _PREFIX.size + length

    def _record(self, opcode: int, data: bytes) -> Iterator[tuple[int, int, bytes]]:
        body = _Body(data)
        if opcode == _MESSAGE:
            channel, _, log_time, _ = _MESSAGE_HEAD.unpack(body.take(_MESSAGE_HEAD.size))
            if channel in self.channels:
                yield channel, log_time, data[_MESSAGE_HEAD.size:]
            else:
                self.orphans += 1
        elif opcode == _SCHEMA:
            key = body.u16()
            name, encoding = body.text(), body.text()
            self.schemas[key] = _Schema(name, encoding, body.take(body.u32()).decode(
                errors='replace'))
        elif opcode == _CHANNEL:
            key, schema_id = body.u16(), body.u16()
            topic, encoding = body.text(), body.text()
            self.channels[key] = _Channel(topic, schema_id, encoding, body.mapping())
        elif opcode == _METADATA:
            name = body.text()
            self.metadata[name] = body.mapping()

    def custom_data(self) -> dict:
        """Return the bag's custom data: rosbag2's final metadata, else ``record``'s record."""
        serialized = self.metadata.get('rosbag2', {}).get('serialized_metadata')
        if serialized:
            custom = _custom_from_yaml(serialized)
            if custom is not None:
                return custom
        return dict(self.metadata.get(durable.CUSTOM_DATA_RECORD, {}))


def _custom_from_yaml(text: str) -> dict | None:
    """Return ``custom_data`` of serialized rosbag2 metadata (with or without its top key)."""
    try:
        info = yaml.safe_load(text)
    except yaml.YAMLError:
        return None
    if isinstance(info, dict) and 'rosbag2_bagfile_information' in info:
        info = info['rosbag2_bagfile_information']
    if not isinstance(info, dict):
        return None
    custom = info.get('custom_data') or {}
    return {str(k): str(v) for k, v in custom.items()} if isinstance(custom, dict) else None


def type_hash(msgtype: str, msgdef: str = '') -> str:
    """
    Return the REP-2011 hash (``RIHS01_...``) of ``msgtype``.

    From the rosbags Jazzy typestore (or an installed ``.msg`` file), else from ``msgdef``, the
    definition the bag holds.

    :raises common.BagError: if the type is known nowhere.
    """
    store = common.typestore()
    if msgtype not in store.fielddefs:
        try:
            common.ensure_type(msgtype)
        except common.BagError:
            if not msgdef:
                raise
            try:
                store.register(get_types_from_msg(msgdef, msgtype))
            except Exception as error:
                raise common.BagError(f"the bag's definition of {msgtype} cannot be read: "
                                      f'{error}') from None
    return store.hash_rihs01(msgtype)


@dataclasses.dataclass
class Result:
    """What ``bag-reindex`` did to one bag."""

    folder: pathlib.Path
    storage: str
    file: pathlib.Path
    messages: int = 0
    topics: int = 0
    span: float = 0.0  # [s] first to last message
    unfinished: bool = False  # the storage file had not been closed
    rewritten: bool = False  # MCAP: the file was written again
    dropped_bytes: int = 0  # MCAP: the cut-off end of the file
    chunks: int = 0
    corrupt_chunks: int = 0
    orphans: int = 0
    rolled_back: bool = False  # SQLite: a transaction open at the kill was rolled back
    seconds: float = 0.0

    def lines(self) -> list:
        """Return what was done, in a few lines."""
        lines = [f'bag-reindex: {self.folder}: wrote metadata.yaml ({self.storage}, '
                 f'{self.file.name}): {self.messages} messages on {self.topics} topics over '
                 f'{self.span:.2f} s, in {self.seconds:.1f} s']
        if self.storage == 'mcap' and self.rewritten:
            text = (f'  the file had not been closed (a killed recorder): written again with '
                    f'the messages of its {self.chunks - self.corrupt_chunks} whole chunks')
            if self.dropped_bytes:
                text += f'; {self.dropped_bytes} bytes at its end (cut off) left out'
            lines.append(text)
        elif self.storage == 'mcap':
            lines.append('  the file was complete (closed): kept as it is')
        if self.corrupt_chunks:
            lines.append(f'  {self.corrupt_chunks} chunks did not fit their own length or '
                         'checksum: left out')
        if self.orphans:
            lines.append(f'  {self.orphans} messages of a channel the file never defined: '
                         'left out')
        if self.rolled_back:
            lines.append('  the database had a transaction open (a killed recorder): rolled '
                         'back (its messages had not been committed)')
        return lines


def _storage_file(path: pathlib.Path) -> tuple[pathlib.Path, pathlib.Path]:
    """Return ``(folder, storage file)`` of the bag at ``path`` (a folder or its file)."""
    if not path.exists():
        raise common.BagError(f'no bag at {path}: it does not exist')
    if path.is_file():
        if path.suffix not in ('.mcap', '.db3'):
            raise common.BagError(f'{path} is neither a bag folder nor a .mcap or .db3 file')
        return path.parent, path
    files = sorted(path.glob('*.mcap')) + sorted(path.glob('*.db3'))
    if not files:
        raise common.BagError(f'{path} holds no .mcap or .db3 file: nothing to reindex')
    if len(files) > 1:
        raise common.BagError(f'{path} holds {len(files)} storage files '
                              f'({", ".join(f.name for f in files)}); bag-reindex rebuilds a '
                              'bag of one file')
    return path, files[0]


def _rewrite_mcap(scan: McapScan, result: Result) -> dict:
    """Write the messages of ``scan`` into a new file that replaces it; return the hashes."""
    folder = result.file.parent
    temporary = folder / f'.{result.file.stem}.reindex'
    if temporary.exists():  # left by a reindex that was itself killed
        shutil.rmtree(temporary)
    writer = Writer(temporary, version=durable.METADATA_VERSION,
                    storage_plugin=StoragePlugin.MCAP)
    hashes = {}
    try:
        writer.open()
        connections = {}
        for channel_id, stamp, data in scan.messages():
            connection = connections.get(channel_id)
            if connection is None:
                channel = scan.channels[channel_id]
                schema = scan.schemas.get(channel.schema_id)
                if schema is None:
                    raise common.BagError(f'{result.file}: the channel of {channel.topic} names '
                                          'a schema the file does not hold')
                rihs01 = type_hash(schema.name, schema.data)
                hashes[(channel.topic, schema.name)] = rihs01
                connection = writer.add_connection(
                    channel.topic, schema.name, msgdef=schema.data or None, rihs01=rihs01,
                    serialization_format=channel.encoding or 'cdr',
                    offered_qos_profiles=parse_qos(
                        channel.metadata.get('offered_qos_profiles', '')),
                    typestore=common.typestore())
                connections[channel_id] = connection
            writer.write(connection, stamp, data)
        for key, value in scan.custom_data().items():
            writer.set_custom_data(key, value)
        writer.close()
    except (WriterError, OSError) as error:
        writer.abort()
        shutil.rmtree(temporary, ignore_errors=True)
        raise common.BagError(f'cannot write the reindexed {result.file}: {error}') from None
    except BaseException:
        writer.abort()
        shutil.rmtree(temporary, ignore_errors=True)
        raise
    written = temporary / f'{temporary.name}.mcap'
    with written.open('rb') as handle:
        os.fsync(handle.fileno())
    os.replace(written, result.file)
    durable.sync_directory(folder)
    shutil.rmtree(temporary, ignore_errors=True)
    return hashes


def _opens(path: pathlib.Path) -> bool:
    """Return True if rosbags reads the storage file ``path`` (its summary is sound)."""
    try:
        reader = Reader(path)
        reader.open()
    except Exception:
        return False
    reader.close()
    return True


def _recorded_hashes(scan: McapScan) -> dict:
    """Return ``{(topic, type): hash}`` from the final rosbag2 metadata a closed file holds."""
    serialized = scan.metadata.get('rosbag2', {}).get('serialized_metadata')
    try:
        info = yaml.safe_load(serialized) if serialized else {}
        info = info.get('rosbag2_bagfile_information', info)
        entries = [entry.get('topic_metadata', {})
                   for entry in info.get('topics_with_message_count') or []]
        return {(meta.get('name'), meta.get('type')): meta['type_description_hash']
                for meta in entries if meta.get('type_description_hash')}
    except (yaml.YAMLError, AttributeError, TypeError):
        return {}


def _reindex_mcap(result: Result) -> tuple[dict, dict]:
    """Check (and if unfinished, rewrite) an MCAP file; return (custom data, type hashes)."""
    scan = McapScan(result.file)
    for _ in scan.messages():
        pass
    result.chunks, result.corrupt_chunks, result.orphans = (scan.chunks, scan.corrupt_chunks,
                                                            scan.orphans)
    if scan.complete and _opens(result.file):
        return scan.custom_data(), _recorded_hashes(scan)
    result.unfinished = True
    result.dropped_bytes = scan.size - scan.end
    rescan = McapScan(result.file)
    hashes = _rewrite_mcap(rescan, result)
    result.rewritten = True
    return rescan.custom_data(), hashes


def _reindex_sqlite(result: Result) -> tuple[dict, bool]:
    """Roll back what a kill left open and check the database; return (custom data, ours)."""
    journal = result.file.with_name(result.file.name + '-journal')
    result.rolled_back = journal.is_file() and journal.stat().st_size > 0
    try:
        connection = sqlite3.connect(f'file:{result.file}?mode=rw', uri=True)
    except sqlite3.Error as error:
        raise common.BagError(f'cannot open {result.file} for writing (needed to roll back '
                              f'what the kill left open): {error}') from None
    try:
        check = connection.execute('PRAGMA quick_check').fetchone()[0]
        if check != 'ok':
            raise common.BagError(f'{result.file} is corrupt: {check}')
        tables = {row[0] for row in connection.execute(
            "SELECT name FROM sqlite_master WHERE type = 'table'")}
        if not {'messages', 'topics'} <= tables:
            raise common.BagError(f'{result.file} is not a rosbag2 database (no messages and '
                                  'topics tables)')
        custom = {}
        if 'metadata' in tables:
            rows = connection.execute('SELECT metadata FROM metadata ORDER BY id').fetchall()
            for (text,) in rows:
                found = _custom_from_yaml(text)
                if found is not None:
                    custom = found
        ours = 'schema' in tables and connection.execute(
            'SELECT ros_distro FROM schema').fetchone() == ('rosbags',)
    except sqlite3.Error as error:
        raise common.BagError(f'cannot read {result.file}: {error} (corrupt?)') from None
    finally:
        connection.close()
    return custom, ours


def _store_sqlite_metadata(path: pathlib.Path, info: dict) -> None:
    """Replace the database's stored metadata by ``info``, as rosbags writes it at close."""
    connection = sqlite3.connect(f'file:{path}?mode=rw', uri=True)
    try:
        with connection:
            connection.execute('DELETE FROM metadata')
            connection.execute('INSERT INTO metadata(metadata_version, metadata) VALUES(?, ?)',
                               (durable.METADATA_VERSION,
                                yaml.safe_dump(info, sort_keys=False).strip()))
    finally:
        connection.close()


def reindex(path) -> Result:
    """
    Rebuild the bag at ``path`` (its folder, or its storage file) and its metadata.yaml.

    :raises common.BagError: if there is no storage file, several, or it cannot be read.
    """
    began = time.monotonic()
    folder, file = _storage_file(pathlib.Path(path))
    storage = 'mcap' if file.suffix == '.mcap' else 'sqlite3'
    result = Result(folder=folder, storage=storage, file=file)
    ours = False
    if storage == 'mcap':
        custom, hashes = _reindex_mcap(result)
    else:
        custom, ours = _reindex_sqlite(result)
        hashes = {}
    try:
        reader = Reader(file)
        reader.open()
    except Exception as error:
        raise common.BagError(f'cannot read {file} after reindexing: {error}') from None
    try:
        topics = []
        for connection in reader.connections:
            rihs01 = (connection.digest or hashes.get((connection.topic, connection.msgtype))
                      or type_hash(connection.msgtype, connection.msgdef.data))
            topics.append((connection.topic, connection.msgtype,
                           dump_qos_v9(connection.ext.offered_qos_profiles), rihs01,
                           connection.msgcount))
        count = reader.message_count
        start = reader.start_time if count else _NO_MESSAGES
        duration = reader.duration - 1 if count else 0
    finally:
        reader.close()
    info = durable.metadata_dict(storage=storage, files=[(file.name, start, duration, count)],
                                 topics=topics, custom_data=custom, start=start,
                                 duration=duration, count=count)
    if ours:
        _store_sqlite_metadata(file, info)
    target = folder / 'metadata.yaml'
    temporary = target.with_suffix('.yaml.tmp')
    temporary.write_text(durable.dump_metadata(info))
    with temporary.open('rb') as handle:
        os.fsync(handle.fileno())
    os.replace(temporary, target)
    durable.sync_directory(folder)
    result.messages, result.topics = count, len(topics)
    result.span = duration / 1e9
    result.seconds = time.monotonic() - began
    return result


def _parse(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog='neurodyn-nav bag-reindex',
        description='Rebuild metadata.yaml of a bag from its storage file (as ros2 bag '
                    'reindex), after its recorder was killed: an unfinished MCAP file is '
                    'written again with every whole record, an SQLite transaction left open is '
                    'rolled back. Runs without ROS.')
    parser.add_argument('bag', type=pathlib.Path, metavar='DIR',
                        help='bag folder (or its single .mcap / .db3 file)')
    return parser.parse_args(argv)


def main(argv=None) -> int:
    """Reindex a bag; return the exit code (1 on a bag error)."""
    options = _parse(sys.argv[1:] if argv is None else argv)
    try:
        result = reindex(options.bag)
    except common.BagError as error:
        print(f'bag-reindex: error: {error}', file=sys.stderr)
        return 1
    print('\n'.join(result.lines()), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
