"""
``neurodyn-nav bag-reindex`` and the durable writer of ``record``, without ROS processes.

A SIGKILL leaves the bytes written so far (the page cache keeps them), so an MCAP bag killed at
any moment is a prefix of the complete file: the test cuts a complete bag at byte offsets all
over it (every flush boundary, a byte either side, inside chunks, inside the summary) and
reindexes each cut. Every cut must give a bag that opens, whose messages are exactly the first
ones, decoded without error, at least all of those flushed before the cut. An SQLite bag is
killed for real (a child process that exits without closing) in the middle of a transaction.
A complete bag whose metadata.yaml is gone gets the same metadata back; the custom data (the
run's parameters) survives a kill; bad paths give one clear line.
"""

import os
import pathlib
import shutil
import sqlite3
import subprocess
import sys

from neurodyn_nav.bag import common, durable, reindex, report
from neurodyn_nav.cli import main as cli_main
import pytest
from test_bag_report import odom_msg
import yaml

BATCH = 50  # messages between two flushes
BATCHES = 8
CUSTOM = {'neurodyn_nav.parameters': '{"robot_simulator": {"rate": 100.0}}', 'note': 'x: y'}
STAMP = 1_760_000_000 * 10**9


def numbered(store, index: int) -> bytes:
    """Return message ``index``: an Odometry at x = index, with up to 2 kB of frame name."""
    msg = odom_msg(0.0, float(index), -float(index))
    msg.pose.covariance[:] = index % 7
    msg.child_frame_id = 'n' * (index % 2000)
    return store.serialize_cdr(msg, 'nav_msgs/msg/Odometry')


def write_flushed(path, *, storage: str = 'mcap', close: bool = True) -> list:
    """Write ``BATCHES`` of ``BATCH`` messages, flushing after each; return each flush's size."""
    store = common.typestore()
    writer = durable.DurableWriter(path, storage=storage, custom_data=CUSTOM)
    writer.create()
    odom = writer.add_connection('/odom', 'nav_msgs/msg/Odometry', typestore=store,
                                 offered_qos_profiles=[common.KNOWN_TOPICS['odom'][1]])
    flag = writer.add_connection('/collision', 'std_msgs/msg/Bool', typestore=store,
                                 offered_qos_profiles=[common.KNOWN_TOPICS['collision'][1]])
    sizes = []
    index = 0
    for _ in range(BATCHES):
        for _ in range(BATCH):
            writer.write(odom, STAMP + index * 10**7, numbered(store, index))
            index += 1
        writer.write(flag, STAMP + index * 10**7, store.serialize_cdr(
            store.types['std_msgs/msg/Bool'](data=False), 'std_msgs/msg/Bool'))
        assert writer.flush() == BATCH + 1
        sizes.append(writer.file.stat().st_size)
    if close:
        writer.close()
    else:
        writer.abort()
    return sizes


def numbers(bag) -> list:
    """Return the numbers of the bag's odometry, in order (each message must decode)."""
    store = common.typestore()
    reader = common.open_bag(bag)
    try:
        out = []
        for connection, _, data in common.read_messages(reader):
            msg = store.deserialize_cdr(data, connection.msgtype)
            if connection.topic == '/odom':
                index = int(msg.pose.pose.position.x)
                assert msg.pose.pose.position.y == -index
                assert msg.child_frame_id == 'n' * (index % 2000)
                assert list(msg.pose.covariance) == [index % 7] * 36
                out.append(index)
        return out
    finally:
        reader.close()


def info_of(bag) -> dict:
    return yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


@pytest.fixture(scope='module')
def complete(tmp_path_factory):
    """Write a complete MCAP bag with flushes; give it and the file size after each flush."""
    bag = tmp_path_factory.mktemp('complete') / 'bag'
    sizes = write_flushed(bag)
    return bag, sizes


def _cuts(sizes, total) -> list:
    cuts = {8, 9, 100, total - 1, total - 8, total - 30, total - 200}
    for size in sizes:
        cuts.update({size - 1, size, size + 1})
    cuts.update(range(sizes[2] + 100, sizes[3], 9001))  # inside a chunk
    cuts.update(range(sizes[-1], total, 500))  # inside the summary
    return sorted(cut for cut in cuts if 8 <= cut < total)


def test_an_mcap_bag_cut_anywhere_opens_with_its_first_messages(complete, tmp_path):
    bag, sizes = complete
    data = (bag / 'bag.mcap').read_bytes()
    cuts = _cuts(sizes, len(data))
    seen = []
    for cut in cuts:
        killed = tmp_path / f'cut{cut}'
        killed.mkdir()
        (killed / f'{killed.name}.mcap').write_bytes(data[:cut])
        with pytest.raises(common.BagError, match='bag-reindex'):
            common.open_bag(killed)
        result = reindex.reindex(killed)
        got = numbers(killed)
        flushed = BATCH * sum(size <= cut for size in sizes)
        assert got == list(range(len(got))), cut  # the first ones, in order, none corrupt
        assert len(got) >= flushed, (cut, len(got), flushed)
        assert len(got) <= flushed + BATCH  # a whole chunk before its index: one more batch
        assert result.messages == len(got) + (len(got) + BATCH - 1) // BATCH  # + collisions
        # made durable when the file was created: lost only by a kill within the creation
        assert info_of(killed)['custom_data'] == CUSTOM or (not got and cut < 200)
        assert report.main([str(killed)]) == (0 if got else 1)
        seen.append((cut, len(got)))
        shutil.rmtree(killed)
    print(f'REINDEX {len(cuts)} cuts of a {len(data)} B bag: ' +
          ', '.join(f'{cut}:{count}' for cut, count in seen[::6]))
    assert seen[-1][1] == BATCH * BATCHES  # a cut in the summary keeps everything


def test_a_complete_bag_gets_its_metadata_back(complete, tmp_path):
    bag, _ = complete
    copy = tmp_path / 'bag'
    shutil.copytree(bag, copy)
    before = info_of(copy)
    (copy / 'metadata.yaml').unlink()
    with pytest.raises(common.BagError, match='bag-reindex'):
        common.open_bag(copy)
    original = (copy / 'bag.mcap').read_bytes()
    result = reindex.reindex(copy)
    assert not result.rewritten and (copy / 'bag.mcap').read_bytes() == original
    assert info_of(copy) == before
    assert numbers(copy) == list(range(BATCH * BATCHES))


def _killed_sqlite(path, *, flushed: int, more: int) -> None:
    """Write with a child process that flushes ``flushed`` messages, writes more, then dies."""
    script = f"""
import os, sys
sys.path[:0] = {sys.path!r}
from neurodyn_nav.bag import common, durable
from test_bag_reindex import numbered
store = common.typestore()
writer = durable.DurableWriter({str(path)!r}, storage='sqlite3', custom_data={CUSTOM!r})
writer.create()
odom = writer.add_connection('/odom', 'nav_msgs/msg/Odometry', typestore=store)
for index in range({flushed + more}):
    writer.write(odom, {STAMP} + index, numbered(store, index))
    if index + 1 == {flushed}:
        writer.flush()
os._exit(9)  # no close: as a SIGKILL
"""
    done = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 9, done.stderr


def test_a_killed_sqlite_bag_rolls_back_and_opens(tmp_path):
    bag = tmp_path / 'bag'
    _killed_sqlite(bag, flushed=300, more=2000)  # 2000 more: pages spill to the file
    assert (bag / 'bag.db3-journal').is_file() and not (bag / 'metadata.yaml').exists()
    with pytest.raises(common.BagError, match='bag-reindex'):
        common.open_bag(bag)
    result = reindex.reindex(bag)
    print('\n'.join(result.lines()))
    assert result.rolled_back and result.messages == 300
    assert numbers(bag) == list(range(300))
    info = info_of(bag)
    assert info['custom_data'] == CUSTOM and info['storage_identifier'] == 'sqlite3'
    assert info['topics_with_message_count'][0]['message_count'] == 300
    with sqlite3.connect(bag / 'bag.db3') as connection:  # the final metadata, as at close
        rows = connection.execute('SELECT metadata FROM metadata').fetchall()
    assert len(rows) == 1 and yaml.safe_load(rows[0][0])['message_count'] == 300


def test_a_closed_sqlite_bag_holds_one_metadata_row(tmp_path):
    bag = tmp_path / 'bag'
    write_flushed(bag, storage='sqlite3')
    with sqlite3.connect(bag / 'bag.db3') as connection:
        rows = connection.execute('SELECT metadata FROM metadata').fetchall()
    assert len(rows) == 1 and yaml.safe_load(rows[0][0])['message_count'] == (BATCH + 1) * 8
    before = info_of(bag)
    (bag / 'metadata.yaml').unlink()
    reindex.reindex(bag)
    assert info_of(bag) == before


def test_an_aborted_mcap_bag_keeps_every_flush(tmp_path):
    bag = tmp_path / 'bag'
    write_flushed(bag, close=False)
    result = reindex.reindex(bag)
    assert result.rewritten and result.dropped_bytes == 0
    assert numbers(bag) == list(range(BATCH * BATCHES))
    assert reindex.reindex(bag).rewritten is False  # a second time: complete now


def test_the_command(tmp_path, capsys):
    bag = tmp_path / 'bag'
    write_flushed(bag, close=False)
    assert cli_main(['bag-reindex', str(bag)]) == 0
    out = capsys.readouterr().out
    print(out)
    assert out.startswith(f'bag-reindex: {bag}: wrote metadata.yaml (mcap, bag.mcap): '
                          f'{(BATCH + 1) * BATCHES} messages on 2 topics')
    assert 'had not been closed' in out


@pytest.mark.parametrize('case, message', [
    ('missing', 'does not exist'),
    ('empty folder', 'holds no .mcap or .db3 file'),
    ('two files', 'holds 2 storage files'),
    ('empty file', 'is empty (0 bytes)'),
    ('not mcap', 'is not an MCAP file'),
    ('not a database', 'cannot'),
])
def test_bad_bags_give_one_line(tmp_path, capsys, case, message):
    bag = tmp_path / 'bag'
    if case != 'missing':
        bag.mkdir()
    if case == 'two files':
        (bag / 'a.mcap').write_bytes(b'')
        (bag / 'b.db3').write_bytes(b'')
    elif case == 'empty file':
        (bag / 'bag.mcap').write_bytes(b'')
    elif case == 'not mcap':
        (bag / 'bag.mcap').write_bytes(b'PK\x03\x04 not an mcap file at all')
    elif case == 'not a database':
        (bag / 'bag.db3').write_bytes(b'SQLite format 3\x00' + os.urandom(100))
    assert reindex.main([str(bag)]) == 1
    err = capsys.readouterr().err
    print(err)
    assert err.startswith('bag-reindex: error: ') and message in err
    assert err.count('\n') == 1 and 'Traceback' not in err


def test_record_refuses_a_bad_flush_interval(tmp_path):
    done = subprocess.run([sys.executable, '-m', 'neurodyn_nav.bag.record', '-o',
                           str(tmp_path / 'bag'), '--flush-interval', '0'],
                          capture_output=True, text=True, timeout=120,
                          cwd=pathlib.Path(__file__).parent.parent)
    assert done.returncode == 1
    assert 'record: error: --flush-interval must be > 0 s, not 0.0' in done.stderr
