"""`fit`: a recording in, the model.* parameter file (that the nodes accept) and a PNG out."""

from achord_common.testing import fresh_context
from achord_comms_model.comms_model_node import CommsModelNode
from achord_comms_model.fit_command import main
from achord_comms_model.propagation import PathLossModel
import numpy as np
import pytest
import yaml

SEED = 20261216
TRUE = PathLossModel(reference_loss_db=38.0, exponent=3.2)


def _recording(tmp_path, n=400, shadowing_db=3.0):
    rng = np.random.default_rng(SEED)
    d = 10.0 ** rng.uniform(0.3, 2.0, n)
    snr = TRUE.predicted_snr_db(d) + rng.normal(0.0, shadowing_db, n)
    links = tmp_path / 'links.csv'
    poses = tmp_path / 'poses.csv'
    links.write_text('stamp_s,node_id,neighbour_id,snr_db\n' + ''.join(
        f'{i},spot1,base,{s:.3f}\n' for i, s in enumerate(snr)))
    poses.write_text('stamp_s,id,x_m,y_m\n,base,0,0\n' + ''.join(
        f'{i},spot1,{x:.4f},0\n' for i, x in enumerate(d)))
    return links, poses


def test_fit_writes_model_parameters_with_their_uncertainty_and_a_png(tmp_path, capsys):
    print(f'seed={SEED}')
    links, poses = _recording(tmp_path)
    out, png = tmp_path / 'model.yaml', tmp_path / 'fit.png'
    assert main([str(links), str(poses), '-o', str(out), '--png', str(png)]) == 0
    err = capsys.readouterr().err
    assert 'fit: 400 samples from 400 measurements' in err
    doc = yaml.safe_load(out.read_text())
    model = doc['/**/comms_model']['ros__parameters']
    assert model['model.exponent'] == pytest.approx(3.2, rel=0.02)
    assert model['model.reference_loss_db'] == pytest.approx(38.0, rel=0.02)
    assert 'model.exponent          = ' in out.read_text() and '+- 0.0' in out.read_text()
    assert png.read_bytes()[:4] == b'\x89PNG'


def test_the_written_file_configures_a_real_comms_model_node(tmp_path):
    links, poses = _recording(tmp_path)
    out = tmp_path / 'model.yaml'
    assert main([str(links), str(poses), '-o', str(out)]) == 0
    fitted = yaml.safe_load(out.read_text())['/**/comms_model']['ros__parameters']
    with fresh_context() as ctx:
        node = CommsModelNode(context=ctx, cli_args=[
            '--ros-args', '-r', '__ns:=/fit_test', '--params-file', str(out)])
        try:
            model = node.config.mesh.model
            assert model.exponent == fitted['model.exponent']
            assert model.reference_loss_db == fitted['model.reference_loss_db']
        finally:
            node.destroy_node()


def test_an_unreadable_or_unfittable_recording_exits_2_saying_why(tmp_path, capsys):
    links = tmp_path / 'links.csv'
    links.write_text('stamp_s,node_id,neighbour_id,snr_db\n1,spot1,base,30\n')
    poses = tmp_path / 'poses.csv'
    poses.write_text('stamp_s,id,x_m,y_m\n,base,0,0\n1,spot1,5,0\n')
    assert main([str(links), str(poses)]) == 2
    assert 'need at least 3' in capsys.readouterr().err
    assert main([str(links)]) == 2
    assert 'links CSV and a poses CSV' in capsys.readouterr().err
    poses.write_text('stamp_s,id,x_m,y_m\n')  # no pose for anyone: nothing to pair
    assert main([str(links), str(poses)]) == 2
    assert '0 usable samples' in capsys.readouterr().err


def test_a_fit_outside_the_parameter_ranges_is_refused(tmp_path, capsys):
    links = tmp_path / 'links.csv'
    poses = tmp_path / 'poses.csv'
    # SNR rising with distance: a negative exponent, which no node would accept.
    links.write_text('stamp_s,node_id,neighbour_id,snr_db\n' + ''.join(
        f'{i},spot1,base,{10 + i}\n' for i in range(5)))
    poses.write_text('stamp_s,id,x_m,y_m\n,base,0,0\n' + ''.join(
        f'{i},spot1,{2 ** i},0\n' for i in range(5)))
    assert main([str(links), str(poses)]) == 2
    assert "parameter 'model.exponent'" in capsys.readouterr().err


def test_an_unwritable_output_or_png_exits_2_saying_why(tmp_path, capsys):
    links, poses = _recording(tmp_path, n=20)
    missing = tmp_path / 'no' / 'such' / 'dir'
    assert main([str(links), str(poses), '-o', str(missing / 'model.yaml')]) == 2
    assert f"cannot write {missing / 'model.yaml'}" in capsys.readouterr().err
    assert main([str(links), str(poses), '--png', str(missing / 'fit.png')]) == 2
    assert f"cannot write {missing / 'fit.png'}" in capsys.readouterr().err


def test_a_failed_fit_says_which_rows_were_left_out(tmp_path, capsys):
    links = tmp_path / 'links.csv'
    links.write_text('stamp_s,node_id,neighbour_id,snr_db\nx,spot1,base,30\n1,spot1,base,nan\n'
                     '2,spot1,base,20\n3,spot9,base,20\n')
    poses = tmp_path / 'poses.csv'
    poses.write_text('stamp_s,id,x_m,y_m\n,base,0,0\n2,spot1,5,0\n')
    assert main([str(links), str(poses)]) == 2
    err = capsys.readouterr().err
    assert 'need at least 3' in err
    assert 'left out: malformed_link_rows 2, no_pose_for_node 1' in err


@pytest.mark.parametrize('nodes, message', [
    ('', "--nodes '' names no node"),
    (' , ', "--nodes ' , ' names no node"),
    ('comms_model,ncds driver', "--nodes: 'ncds driver' is not a valid ROS node name"),
])
def test_nodes_that_give_no_usable_block_exit_2_and_write_nothing(
        tmp_path, capsys, nodes, message):
    # An empty list wrote a file of comments only: every node kept its default model.
    links, poses = _recording(tmp_path, n=20)
    out = tmp_path / 'model.yaml'
    assert main([str(links), str(poses), '-o', str(out), '--nodes', nodes]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()
