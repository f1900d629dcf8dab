"""`fit` recovers the channel model a simulator recording was made with (within 2 %)."""

import os
import pathlib
import subprocess

from achord_comms_model.propagation import PathLossModel
from achord_sim.link_recording import record_links, write_csv
from achord_sim.radio_channel import ChannelModel
import pytest
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[2]
FIT = ROOT / 'install' / 'achord_comms_model' / 'lib' / 'achord_comms_model' / 'fit'
# Not the defaults (34 dB, 3.83): a fit that returned them would fail.
TRUE = PathLossModel(reference_loss_db=40.0, exponent=2.9)
SEED = 20261216


def _record(tmp_path, **kwargs):
    recording = record_links(ChannelModel(path_loss=TRUE), seed=SEED, **kwargs)
    links, poses = tmp_path / 'links.csv', tmp_path / 'poses.csv'
    write_csv(recording, links, poses)
    return recording, links, poses


def test_the_recording_has_every_robots_links_and_poses(tmp_path):
    recording, links, poses = _record(tmp_path, robots=3, duration_s=60.0, radios=[(30.0, 0.0)])
    members = {p[1] for p in recording.poses}
    assert members == {'base', 'radio0', 'spot1', 'spot2', 'spot3'}
    assert {(node, other) for _, node, other, _ in recording.links} >= {
        ('spot1', 'base'), ('spot1', 'radio0'), ('spot2', 'spot1')}
    assert all(snr > 0 for *_, snr in recording.links)  # a radio reports what it hears
    assert links.read_text().startswith('stamp_s,node_id,neighbour_id,snr_db\n')
    assert ',base,0.0,0.0' in poses.read_text()  # a fixed member: no stamp


@pytest.mark.skipif(not FIT.exists(), reason=f'{FIT} is not built (colcon build)')
def test_fit_recovers_exponent_and_reference_loss_within_2_percent(tmp_path):
    print(f'seed={SEED}')
    recording, links, poses = _record(tmp_path, robots=3, duration_s=120.0,
                                      shadowing_std_db=4.0)
    out, png = tmp_path / 'model.yaml', tmp_path / 'fit.png'
    done = subprocess.run([str(FIT), str(links), str(poses), '-o', str(out), '--png', str(png)],
                          env=dict(os.environ), capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    doc = yaml.safe_load(out.read_text())
    assert set(doc) == {'/**/comms_model', '/**/ncds_driver'}
    model = doc['/**/comms_model']['ros__parameters']
    assert model['model.exponent'] == pytest.approx(TRUE.exponent, rel=0.02)
    assert model['model.reference_loss_db'] == pytest.approx(TRUE.reference_loss_db, rel=0.02)
    assert model['model.reference_distance_m'] == 1.0
    assert doc['/**/ncds_driver']['ros__parameters'] == model
    assert f'{len(recording.links)} samples' in done.stderr
    assert '+-' in out.read_text()  # the standard errors, as comments
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 10_000
