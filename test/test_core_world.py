"""Map loading (map_server YAML + PGM/PNG), flips, thresholds, errors; obstacle layers."""

import pathlib
import sys

from neurodyn_nav.core.world import GridGeometry, inflate, load_map, MapError, OccupancyMap, \
    resample, save_map, World
import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))
from docs.make_maps import asymmetric  # noqa: E402, I100

NAV2_MAPS = pathlib.Path(__file__).resolve().parents[1] / 'config' / 'maps' / 'nav2'


def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_asymmetric_map_reads_the_right_way_up(tmp_path):
    original = asymmetric()
    save_map(tmp_path / 'asym.yaml', original)
    loaded = load_map(tmp_path / 'asym.yaml')
    assert loaded.geometry == original.geometry
    assert np.array_equal(loaded.data, original.data)
    # the bottom wall is at y = 0 (row iy = 0 of the grid), i.e. the LAST image row
    assert loaded.data[0].min() == 100 and loaded.data[-1].max() == 0
    # a point just above the origin corner is in the occupied bottom row
    world = World(loaded)
    assert not world.is_free(-1.4, 2.1) and world.is_free(2.0, 4.9)


def test_pgm_with_comments_and_thresholds(tmp_path):
    # 3 x 2 image, top row: black (occupied), mid grey (unknown), white (free)
    pixels = bytes([0, 205, 254, 254, 254, 0])
    (tmp_path / 'm.pgm').write_bytes(b'P5\n# a comment\n3 2\n# another\n255\n' + pixels)
    _write(tmp_path, 'm.yaml', 'image: m.pgm\nresolution: 0.05\norigin: [-1.0, 2.0, 0.0]\n'
           'negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n')
    grid = load_map(tmp_path / 'm.yaml')
    assert grid.geometry == GridGeometry(3, 2, 0.05, -1.0, 2.0)
    assert grid.data.tolist() == [[0, 0, 100], [100, -1, 0]]  # row 0 = bottom = last image row
    _write(tmp_path, 'n.yaml', 'image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 1\n')
    # negated: p = value/255, so the grey 205 (p = 0.80) is occupied too
    assert load_map(tmp_path / 'n.yaml').data.tolist() == [[100, 100, 0], [0, 100, 100]]


def test_png_maps_load(tmp_path):
    from PIL import Image
    Image.fromarray(np.array([[0, 255], [255, 255]], dtype=np.uint8)).save(tmp_path / 'p.png')
    _write(tmp_path, 'p.yaml', 'image: p.png\nresolution: 1\norigin: [0, 0, 0]\n')
    assert load_map(tmp_path / 'p.yaml').data.tolist() == [[0, 0], [100, 0]]


@pytest.mark.parametrize('text, message', [
    ('image: x.pgm\norigin: [0, 0, 0]\n', "missing field 'resolution'"),
    ('image: x.pgm\nresolution: -1\norigin: [0, 0, 0]\n', 'must be > 0'),
    ('image: x.pgm\nresolution: 1\norigin: [0, 0]\n', 'origin'),
    ('image: x.pgm\nresolution: 1\norigin: [0, 0, 0.5]\n', 'rotated'),
    ('image: x.pgm\nresolution: .nan\norigin: [0, 0, 0]\n', 'finite'),
    ('image: missing.pgm\nresolution: 1\norigin: [0, 0, 0]\n', 'not found'),
    ('image: x.pgm\nresolution: 1\norigin: [0, 0, 0]\nmode: weird\n', 'mode'),
    (': : :\n', 'YAML'),
])
def test_broken_map_files_give_clear_errors(tmp_path, text, message):
    (tmp_path / 'x.pgm').write_bytes(b'P5\n2 2\n255\n' + bytes(4))
    path = _write(tmp_path, 'bad.yaml', text)
    with pytest.raises(MapError, match=message) as info:
        load_map(path)
    assert 'bad.yaml' in str(info.value) or 'missing.pgm' in str(info.value)


def test_truncated_and_foreign_images_are_refused(tmp_path):
    _write(tmp_path, 'm.yaml', 'image: m.pgm\nresolution: 1\norigin: [0, 0, 0]\n')
    (tmp_path / 'm.pgm').write_bytes(b'P5\n4 4\n255\n' + bytes(5))
    with pytest.raises(MapError, match='truncated'):
        load_map(tmp_path / 'm.yaml')
    (tmp_path / 'm.pgm').write_bytes(b'P6\n4 4\n255\n' + bytes(48))
    with pytest.raises(MapError, match='not a PGM'):
        load_map(tmp_path / 'm.yaml')


@pytest.mark.parametrize('name, size, origin', [
    ('depot', (604, 307), (0.0, 0.0)),
    ('tb3_sandbox', (384, 384), (-10.0, -10.0)),
    ('smoothers_world', (300, 300), (0.0, 0.0)),
])
def test_nav2_maps_load(name, size, origin):
    grid = load_map(NAV2_MAPS / f'{name}.yaml')
    g = grid.geometry
    assert (g.nx, g.ny) == size and (g.origin_x, g.origin_y) == origin and g.resolution == 0.05
    values = set(np.unique(grid.data).tolist())
    assert values <= {-1, 0, 100} and {0, 100} <= values


def test_world_layers_boxes_inflation_and_resample():
    geometry = GridGeometry(10, 8, 0.5, 1.0, -1.0)
    world = World(OccupancyMap(geometry, np.zeros((8, 10))), robot_radius=0.5)
    assert world.add_box([2.0, 0.0, 2.2, 0.6]) == 2  # cells (2, 2) and (2, 3): inclusive
    assert world.raw_mask().sum() == 2
    assert world.occupied().sum() == 2 + 6  # inflated by one cell (4-neighbourhood)
    world.remove_box([0.0, -5.0, 9.0, 9.0])
    assert not world.occupied().any()
    assert geometry.cell_of(1.0, -1.0) == (0, 0) and geometry.cell_of(0.99, 0.0) is None
    assert geometry.cell_of(float('nan'), 0.0) is None
    mask = np.zeros((5, 5), dtype=bool)
    mask[2, 2] = True
    assert inflate(mask, 1.5).sum() == 9
    fine = GridGeometry(4, 4, 0.25, 0.0, 0.0)
    coarse = GridGeometry(2, 2, 0.5, 0.0, 0.0)
    data = np.arange(16).reshape(4, 4)
    assert resample(data, fine, coarse).tolist() == [[5, 7], [13, 15]]


def test_planner_handles_a_real_nav2_map():
    from neurodyn_nav.cli.bench import bench_nav2_map
    figures = bench_nav2_map(NAV2_MAPS / 'tb3_sandbox.yaml')
    print(f'tb3_sandbox: {figures}')
    assert figures['neurons'] == 384 * 384 * 24
    assert figures['reached_goal'] and figures['hops'] > 50


def test_a_change_is_inflated_and_reduced_in_its_box_as_the_whole_map_is():
    """World.occupied and Planner.planning_mask after a change: the whole map's result."""
    from neurodyn_nav.core.world import downsample, downsample_changed, inflate, inflate_changed
    rng = np.random.default_rng(4)
    for trial in range(30):
        ny, nx = rng.integers(5, 60, 2)
        old = rng.random((ny, nx)) < 0.1
        new = old.copy()
        y, x = rng.integers(0, ny), rng.integers(0, nx)
        h, w = rng.integers(1, 8, 2)
        new[y:y + h, x:x + w] = rng.random() < 0.5
        if trial % 5 == 0:
            new = old.copy()  # no change
        radius = float(rng.uniform(0.0, 4.0))
        assert np.array_equal(inflate_changed(new, old, inflate(old, radius), radius),
                              inflate(new, radius))
        factor = int(rng.integers(1, 6))
        assert np.array_equal(downsample_changed(new, old, downsample(old, factor), factor),
                              downsample(new, factor))
