"""Recordings in CSV (and MCAP where installed) become (distance, SNR) samples, or say why not."""

import math

from achord_comms_model.recording import (LinkMeasurement, pair, PoseSample, read_csv,
                                          read_recording, Recording, RecordingError)
import numpy as np
import pytest


def _write(path, text):
    path.write_text(text)
    return path


def test_csv_links_and_poses_pair_into_distances(tmp_path):
    links = _write(tmp_path / 'links.csv', '# measured on site\n'
                   'stamp_s,node_id,neighbour_id,snr_db,tx_power_dbm,noise_dbm\n'
                   '1.0,spot1,base,40.0,,\n'
                   '2.0,spot1,base,35.0,23.0,-95.0\n')
    poses = _write(tmp_path / 'poses.csv', 'stamp_s,id,x_m,y_m,z_m\n'
                   ',base,0,0,0\n1.0,spot1,3,4,0\n2.1,spot1,6,8,0\n')
    samples = pair(read_csv(links, poses), tx_power_dbm=20.0, noise_dbm=-90.0)
    assert list(samples.distance_m) == [5.0, 10.0]
    assert list(samples.path_loss_db) == [20.0 + 90.0 - 40.0, 23.0 + 95.0 - 35.0]
    assert not samples.unpaired


def test_malformed_rows_are_counted_not_fitted(tmp_path):
    links = _write(tmp_path / 'links.csv', 'stamp_s,node_id,neighbour_id,snr_db\n'
                   '1.0,spot1,base,40.0\nx,spot1,base,40\n1.0,,base,3\n1.0,spot1,base,nan\n')
    poses = _write(tmp_path / 'poses.csv', 'stamp_s,id,x_m,y_m\n,base,0,0\n1,spot1,1,one\n')
    recording = read_csv(links, poses)
    assert len(recording.links) == 1 and len(recording.poses) == 1
    assert recording.rejected == {'malformed_link_rows': 3, 'malformed_pose_rows': 1}


def test_a_missing_column_or_file_is_a_clear_error(tmp_path):
    links = _write(tmp_path / 'links.csv', 'stamp_s,node,neighbour_id,snr_db\n')
    poses = _write(tmp_path / 'poses.csv', 'stamp_s,id,x_m,y_m\n')
    with pytest.raises(RecordingError, match='missing column.*node_id'):
        read_csv(links, poses)
    with pytest.raises(RecordingError, match='cannot read .*nope.csv'):
        read_csv(tmp_path / 'nope.csv', poses)
    with pytest.raises(RecordingError, match='links CSV and a poses CSV'):
        read_recording([links])


def test_a_measurement_without_a_pose_near_its_time_is_unpaired():
    recording = Recording(
        links=[LinkMeasurement(10.0, 'spot1', 'base', 30.0),
               LinkMeasurement(10.0, 'spot1', 'radio7', 30.0),
               LinkMeasurement(50.0, 'spot1', 'base', 30.0)],
        poses=[PoseSample(None, 'base', 0.0, 0.0), PoseSample(10.4, 'spot1', 0.0, 20.0)])
    samples = pair(recording, tx_power_dbm=20.0, noise_dbm=-90.0, max_pose_gap_s=1.0)
    assert list(samples.distance_m) == [20.0]
    assert samples.unpaired == {'no_pose_for_neighbour': 1, 'no_pose_for_node': 1}


def test_radio_powers_from_the_mesh_nodes_apply_where_the_row_has_none():
    recording = Recording(links=[LinkMeasurement(0.0, 'spot1', 'radio1', 30.0)],
                          poses=[PoseSample(None, 'radio1', 10.0, 0.0),
                                 PoseSample(0.0, 'spot1', 0.0, 0.0)],
                          radio={'radio1': (17.0, math.nan), 'spot1': (math.nan, -93.0)})
    samples = pair(recording, tx_power_dbm=20.0, noise_dbm=-90.0)
    assert samples.path_loss_db == pytest.approx(np.array([17.0 + 93.0 - 30.0]))


def test_mcap_recordings_read_link_status_poses_and_mesh_nodes(tmp_path):
    pytest.importorskip('mcap_ros2.writer', reason='mcap-ros2-support is not installed')
    from mcap_recording import write_mcap
    path = tmp_path / 'rec.mcap'
    write_mcap(path, links=[(1.0, 'spot1', [('base', 40.0), ('spot2', math.nan)])],
               poses=[(1.0, 'spot1', 3.0, 4.0)], fixed=[('base', 0.0, 0.0, 21.0, -91.0)])
    recording = read_recording([path])
    assert recording.links == [LinkMeasurement(1.0, 'spot1', 'base', 40.0)]
    assert recording.rejected == {'links_without_snr': 1}
    samples = pair(recording, tx_power_dbm=20.0, noise_dbm=-90.0)
    assert list(samples.distance_m) == [5.0]
    assert list(samples.path_loss_db) == [21.0 + 90.0 - 40.0]  # base's tx; spot1's noise: default


def test_a_file_that_is_not_mcap_is_a_clear_error(tmp_path):
    pytest.importorskip('mcap.reader', reason='mcap is not installed')
    bad = _write(tmp_path / 'bad.mcap', 'not an mcap file')
    with pytest.raises(RecordingError, match='not a readable MCAP file'):
        read_recording([bad])


def test_a_pose_row_with_a_non_finite_stamp_is_counted_and_does_not_hide_the_others(tmp_path):
    # A NaN stamp sorted among the others used to break the nearest-in-time lookup, so the
    # pose at t = 1 was missed; nan/inf rows themselves were neither used nor counted.
    links = _write(tmp_path / 'links.csv', 'stamp_s,node_id,neighbour_id,snr_db\n'
                   '1.0,spot1,base,40.0\n2.0,spot1,base,35.0\n')
    poses = _write(tmp_path / 'poses.csv', 'stamp_s,id,x_m,y_m\n,base,0,0\n'
                   'nan,spot1,7,0\n1,spot1,3,4\n2,spot1,6,8\ninf,spot1,9,0\n-inf,spot1,9,0\n')
    recording = read_csv(links, poses)
    assert recording.rejected == {'malformed_pose_rows': 3}
    samples = pair(recording, tx_power_dbm=20.0, noise_dbm=-90.0)
    assert list(samples.distance_m) == [5.0, 10.0]
    assert not samples.unpaired


@pytest.mark.parametrize('content', [b'\xba\xad\xf0\x0d\n\xff\xfe', 'stamp_s,node_id,neighbour_id,'
                                     'snr_db\n1,' + 'a' * 200_000 + ',base,3\n'])
def test_a_csv_that_is_not_text_or_has_a_huge_field_is_a_clear_error(tmp_path, content):
    links = tmp_path / 'links.csv'
    if isinstance(content, bytes):
        links.write_bytes(content)
    else:
        links.write_text(content)
    poses = _write(tmp_path / 'poses.csv', 'stamp_s,id,x_m,y_m\n,base,0,0\n')
    with pytest.raises(RecordingError, match='links.csv'):
        read_csv(links, poses)
