"""
A rosbags bag writer that makes what it has written durable on request (``flush``).

The rosbags :class:`~rosbags.rosbag2.Writer` keeps its messages in memory until it is closed:
the MCAP storage in its pending chunk (up to 1 MiB), the SQLite 3 storage in one open
transaction. A recorder killed with SIGKILL then leaves nothing readable. :class:`DurableWriter`
wraps it and, on :meth:`DurableWriter.flush`, closes the pending MCAP chunk (rosbags'
``close_chunk``: the chunk, then its message indexes) and writes it to the file, or commits the
SQLite transaction; then it syncs the file to the disk (``fsync``). What was flushed survives a
SIGKILL (and, synced, a power cut); ``neurodyn-nav bag-reindex`` (:mod:`neurodyn_nav.bag.reindex`)
makes such a bag whole again. The bag's custom data (the run's parameters) is made durable at
:meth:`DurableWriter.create`, inside the storage file: an MCAP Metadata record
(:data:`CUSTOM_DATA_RECORD`), a row of the SQLite ``metadata`` table (replaced by the final one
at close), where ``bag-reindex`` finds it.

rosbags has no public call for either flush; this module is the only one that touches its
storage objects, and it checks at open that they are the ones it knows (rosbags 0.11).
"""

import io
import os
import pathlib

from neurodyn_nav.bag import common
from rosbags.rosbag2 import storage_mcap
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
import yaml

#: The storages ``record`` writes: ``--storage`` name -> rosbags storage plugin.
STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
#: Name of the MCAP Metadata record that holds the bag's custom data from the start.
CUSTOM_DATA_RECORD = 'neurodyn_nav.custom_data'
METADATA_VERSION = 9
_OP_METADATA = 0x0C  # MCAP opcode of a Metadata record


def metadata_dict(*, storage: str, files: list, topics: list, custom_data: dict | None,
                  start: int, duration: int, count: int) -> dict:
    """
    Return rosbag2 metadata (``rosbag2_bagfile_information``, version 9) as rosbags writes it.

    ``files``: ``[(name, start, duration, count)]``; ``topics``: ``[(name, type, offered QoS
    as a YAML list, type hash, count)]``.
    """
    return {
        'version': METADATA_VERSION,
        'storage_identifier': storage,
        'relative_file_paths': [name for name, *_ in files],
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': count,
        'topics_with_message_count': [
            {'topic_metadata': {'name': name, 'type': msgtype, 'serialization_format': 'cdr',
                                'offered_qos_profiles': qos, 'type_description_hash': rihs01},
             'message_count': topic_count}
            for name, msgtype, qos, rihs01, topic_count in topics],
        'compression_format': '',
        'compression_mode': '',
        'files': [{'path': name, 'starting_time': {'nanoseconds_since_epoch': file_start},
                   'duration': {'nanoseconds': file_duration}, 'message_count': file_count}
                  for name, file_start, file_duration, file_count in files],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': 'rosbags',
    }


def dump_metadata(info: dict) -> str:
    """Return ``info`` (:func:`metadata_dict`) as the text of a metadata.yaml."""
    return yaml.safe_dump({'rosbag2_bagfile_information': info}, default_flow_style=False,
                          sort_keys=False)


def sync_directory(path: pathlib.Path) -> None:
    """Sync the directory ``path`` (a new file's entry in it) to the disk."""
    handle = os.open(path, os.O_RDONLY)
    try:
        os.fsync(handle)
    finally:
        os.close(handle)


def _mcap_metadata_record(name: str, values: dict) -> io.BytesIO:
    """Return the body of an MCAP Metadata record (name, then a string map), rosbags' helpers."""
    record = io.BytesIO()
    storage_mcap.write_string(record, name)
    entries = io.BytesIO()
    for key, value in values.items():
        storage_mcap.write_string(entries, str(key))
        storage_mcap.write_string(entries, str(value))
    storage_mcap.write_uint32(record, entries.tell())
    record.write(entries.getbuffer())
    return record


class DurableWriter:
    """A rosbags ``Writer`` (version 9) whose :meth:`flush` makes everything written durable."""

    def __init__(self, path, *, storage: str = 'mcap', custom_data: dict | None = None,
                 sync: bool = True) -> None:
        """
        Prepare the bag folder ``path`` (made by :meth:`create`; it must not exist yet).

        ``sync``: :meth:`flush` also syncs the storage file to the disk (``fsync``), so that a
        power cut keeps it too; without, a flush survives the death of the process only.

        :raises common.BagError: if the storage is unknown or ``path`` exists.
        """
        if storage not in STORAGES:
            raise common.BagError(f"unknown storage '{storage}': use one of {sorted(STORAGES)}")
        self.path = pathlib.Path(path)
        self.storage = storage
        self._sync = sync
        self._custom = {str(key): str(value) for key, value in (custom_data or {}).items()}
        try:
            self._writer = Writer(self.path, version=METADATA_VERSION,
                                  storage_plugin=STORAGES[storage])
        except WriterError as error:
            raise common.BagError(f'cannot write the bag {self.path}: {error}') from None
        for key, value in self._custom.items():
            self._writer.set_custom_data(key, value)
        self._pending = 0
        self._provisional_row = None
        self._open = False

    @property
    def pending(self) -> int:
        """Return the messages written since the last flush (lost if the process dies now)."""
        return self._pending

    @property
    def file(self) -> pathlib.Path:
        """Return the path of the storage file: ``DIR/DIR.mcap`` or ``DIR/DIR.db3``."""
        return self._writer.storage.path

    def create(self) -> None:
        """
        Create the bag folder and its storage file; make the custom data durable at once.

        :raises common.BagError: if the folder exists, or rosbags is not a version this module
            knows how to flush.
        """
        try:
            self._writer.open()
        except WriterError as error:
            raise common.BagError(f'cannot write the bag {self.path}: {error}') from None
        self._open = True
        storage = self._writer.storage
        needed = (('chunk', 'bio', 'close_chunk') if self.storage == 'mcap'
                  else ('conn', 'cursor'))
        missing = [name for name in needed if not hasattr(storage, name)]
        if missing:
            self._writer.abort()
            raise common.BagError(
                f'the installed rosbags writes {self.storage} without {", ".join(missing)}: '
                'record cannot flush it (neurodyn_nav needs rosbags 0.11, requirements.txt)')
        if self.storage == 'mcap':
            if self._custom:
                storage_mcap.write_record(storage.bio, _OP_METADATA, _mcap_metadata_record(
                    CUSTOM_DATA_RECORD, self._custom))
        else:
            info = metadata_dict(storage='sqlite3', files=[(self.file.name, 0, 0, 0)],
                                 topics=[], custom_data=self._custom, start=0, duration=0,
                                 count=0)
            storage.cursor.execute(
                'INSERT INTO metadata(metadata_version, metadata) VALUES(?, ?)',
                (METADATA_VERSION, yaml.safe_dump(info, sort_keys=False).strip()))
            self._provisional_row = storage.cursor.lastrowid
        self._flush_storage()
        sync_directory(self.path)

    def add_connection(self, topic: str, msgtype: str, **kwargs):
        """Add a topic to the bag (rosbags ``Writer.add_connection``); return its connection."""
        return self._writer.add_connection(topic, msgtype, **kwargs)

    def write(self, connection, timestamp: int, data) -> None:
        """Write one message (raw CDR, ``timestamp`` in ns since the epoch)."""
        self._writer.write(connection, timestamp, data)
        self._pending += 1

    def flush(self) -> int:
        """
        Make every message written so far durable; return how many were pending.

        MCAP: the pending chunk is closed (with its message indexes) and written; SQLite 3: the
        transaction is committed. Then the file is synced to the disk (unless ``sync`` was
        False). A SIGKILL afterwards loses none of them.
        """
        pending = self._pending
        storage = self._writer.storage
        if self.storage == 'mcap' and storage.chunk.bio.tell():
            storage.close_chunk()
        self._flush_storage()
        self._pending = 0
        return pending

    def _flush_storage(self) -> None:
        storage = self._writer.storage
        if self.storage == 'mcap':
            storage.bio.flush()
            if self._sync:
                os.fsync(storage.bio.fileno())
        else:
            storage.conn.commit()  # sqlite syncs its journal and the database itself

    def close(self) -> None:
        """Close the bag: MCAP summary and footer / SQLite commit, and metadata.yaml."""
        if not self._open:
            return
        self._open = False
        if self._provisional_row is not None:  # the final metadata replaces it
            self._writer.storage.cursor.execute('DELETE FROM metadata WHERE id = ?',
                                                (self._provisional_row,))
        self._writer.close()
        self._pending = 0

    def abort(self) -> None:
        """Close the storage without an index or metadata.yaml (what was flushed stays)."""
        if self._open:
            self._open = False
            self._writer.abort()
