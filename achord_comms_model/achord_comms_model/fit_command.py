"""
`fit`: the path-loss model of a deployment, fitted from recorded link measurements and poses.

    ros2 run achord_comms_model fit links.csv poses.csv -o model.yaml --png fit.png
    ros2 run achord_comms_model fit recording.mcap -o model.yaml --png fit.png

It pairs every measured link SNR with the distance between its two ends (recording.py), fits
PL(d0) and eta by least squares (fit.py) and writes the deployment's `model.*` parameters as a
parameter file for the nodes that use them (the comms model and the NCDS driver), to give after
the deployment: `--params-file deployment.yaml --params-file model.yaml`. The fitted values,
their standard errors and the fit quality are printed and written as comments in the file; the
PNG shows the samples, the fitted line and the +-1 sigma shadowing band.

Exit code 0 on success, 2 when the recording cannot be read or fitted or an output cannot be
written (the message says why, with the rows left out by reason).
"""

from __future__ import annotations

import argparse
import datetime
import pathlib
import re
import sys
from typing import Callable, Sequence

from achord_common.param_spec import ParameterError

from achord_comms_model.config import COMMS_MODEL_SPECS
from achord_comms_model.errors import CommsModelError
from achord_comms_model.fit import fit_path_loss, PathLossFit
from achord_comms_model.propagation import (DEFAULT_NOISE_DBM, DEFAULT_REFERENCE_DISTANCE_M,
                                            DEFAULT_TX_POWER_DBM)
from achord_comms_model.recording import (DEFAULT_MAX_POSE_GAP_S, DEFAULT_POSE_TOPIC, pair,
                                          PairedSamples, read_recording)

DEFAULT_NODES = ('comms_model', 'ncds_driver')
_NODE_NAME = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')
_SPECS = {s.name: s for s in COMMS_MODEL_SPECS}


def model_parameters(fit: PathLossFit) -> dict[str, float]:
    """Return the model.* parameters of a fit, checked against the nodes' declared ranges."""
    values = {'model.reference_loss_db': round(fit.reference_loss_db, 3),
              'model.exponent': round(fit.exponent, 4),
              'model.reference_distance_m': float(fit.reference_distance_m)}
    for name, value in values.items():
        try:
            _SPECS[name].check(value)
        except ParameterError as error:
            raise CommsModelError(f'the fit is not a usable model: {error}') from None
    return values


def parameters_yaml(fit: PathLossFit, *, source: str, nodes: Sequence[str] = DEFAULT_NODES,
                    namespace: str = '/**') -> str:
    """Return the parameter file (one block per node) with the fit as comments."""
    values = model_parameters(fit)
    lines = [
        f'# Path-loss model fitted by `fit` from {source}',
        f'# on {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC: '
        f'{fit.samples} samples ({fit.rejected} rejected).',
        f'#   model.reference_loss_db = {fit.reference_loss_db:.3f} '
        f'+- {fit.reference_loss_stderr_db:.3f} dB (standard error)',
        f'#   model.exponent          = {fit.exponent:.4f} +- {fit.exponent_stderr:.4f}',
        f'#   R^2 = {fit.r_squared:.4f}, residual std (shadowing) = {fit.residual_std_db:.2f} dB',
        '# Give it after the deployment: --params-file deployment.yaml --params-file <this>',
    ]
    for node in nodes:
        lines += [f'{namespace.rstrip("/")}/{node}:', '  ros__parameters:']
        lines += [f'    {name}: {value!r}' for name, value in values.items()]
    return '\n'.join(lines) + '\n'


def write_png(path: pathlib.Path, samples: PairedSamples, fit: PathLossFit) -> None:
    """Draw the samples, the fitted line and its +-1 sigma band into a PNG (matplotlib Agg)."""
    import numpy as np
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as error:
        raise CommsModelError(f'--png needs matplotlib ({error})') from None
    figure = Figure(figsize=(7.0, 4.5), dpi=100)
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    d = samples.distance_m
    axes.scatter(d, samples.path_loss_db, s=6, alpha=0.4, label=f'{fit.samples} samples')
    good = d > 0
    if good.any():
        line_d = np.geomspace(max(d[good].min(), fit.reference_distance_m * 0.5),
                              d[good].max(), 200)
        line = fit.model().path_loss_db(line_d)
        axes.plot(line_d, line, color='C3',
                  label=f'PL(d0) = {fit.reference_loss_db:.2f} +- '
                        f'{fit.reference_loss_stderr_db:.2f} dB, '
                        f'eta = {fit.exponent:.3f} +- {fit.exponent_stderr:.3f}')
        axes.fill_between(line_d, line - fit.residual_std_db, line + fit.residual_std_db,
                          color='C3', alpha=0.15,
                          label=f'+-1 sigma shadowing ({fit.residual_std_db:.1f} dB)')
    axes.set_xscale('log')
    axes.set_xlabel('distance (m)')
    axes.set_ylabel('path loss (dB)')
    axes.set_title(f'Log-distance path-loss fit (R^2 = {fit.r_squared:.3f})')
    axes.grid(True, which='both', alpha=0.3)
    axes.legend(loc='lower right', fontsize='small')
    figure.tight_layout()
    figure.savefig(str(path), format='png')


def run(argv: Sequence[str]) -> int:
    """Parse the arguments, fit, write the outputs; return the exit code."""
    parser = argparse.ArgumentParser(prog='fit', description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('recording', nargs='+',
                        help='links.csv poses.csv, or one or more .mcap files')
    parser.add_argument('-o', '--output', type=pathlib.Path,
                        help='parameter file to write (default: print it)')
    parser.add_argument('--png', type=pathlib.Path, help='PNG of the fit to write')
    parser.add_argument('--tx-power-dbm', type=float, default=DEFAULT_TX_POWER_DBM,
                        help='transmit power where the recording has none (default: '
                             '%(default)s)')
    parser.add_argument('--noise-dbm', type=float, default=DEFAULT_NOISE_DBM,
                        help='noise floor where the recording has none (default: %(default)s)')
    parser.add_argument('--reference-distance-m', type=float,
                        default=DEFAULT_REFERENCE_DISTANCE_M,
                        help='reference distance d0 (default: %(default)s)')
    parser.add_argument('--min-distance-m', type=float, default=0.0,
                        help='leave out links shorter than this (near field; default: none)')
    parser.add_argument('--max-pose-gap-s', type=float, default=DEFAULT_MAX_POSE_GAP_S,
                        help='largest time between a measurement and the pose used for it '
                             '(default: %(default)s)')
    parser.add_argument('--pose-topic', default=DEFAULT_POSE_TOPIC,
                        help='MCAP pose topics, {id} the member id (default: %(default)s)')
    parser.add_argument('--nodes', default=','.join(DEFAULT_NODES),
                        help='nodes to write the model.* block for (default: %(default)s)')
    parser.add_argument('--namespace', default='/**',
                        help="namespace of those blocks (default: '/**', every robot)")
    options = parser.parse_args(argv)
    dropped: dict[str, int] = {}
    try:
        nodes = _node_names(options.nodes)
        recording = read_recording(options.recording, pose_topic=options.pose_topic)
        samples = pair(recording, tx_power_dbm=options.tx_power_dbm,
                       noise_dbm=options.noise_dbm, max_pose_gap_s=options.max_pose_gap_s)
        dropped = {**recording.rejected, **samples.unpaired}
        near = samples.distance_m < options.min_distance_m
        if near.any():
            dropped['shorter_than_min_distance'] = int(near.sum())
        fit = fit_path_loss(samples.distance_m[~near], samples.path_loss_db[~near],
                            reference_distance_m=options.reference_distance_m)
        text = parameters_yaml(fit, source=' '.join(options.recording), nodes=nodes,
                               namespace=options.namespace)
        if options.png is not None:
            _write(options.png, lambda: write_png(options.png, samples, fit))
        if options.output is not None:
            _write(options.output, lambda: options.output.write_text(text, encoding='utf-8'))
    except CommsModelError as error:
        print(f'fit: error: {error}{_left_out(dropped)}', file=sys.stderr)
        return 2
    print(f'fit: {fit.samples} samples from {len(recording.links)} measurements'
          + _left_out(dropped), file=sys.stderr)
    print(f'fit: PL(d0) = {fit.reference_loss_db:.3f} +- {fit.reference_loss_stderr_db:.3f} dB'
          f' at d0 = {fit.reference_distance_m:g} m, eta = {fit.exponent:.4f} +- '
          f'{fit.exponent_stderr:.4f}, R^2 = {fit.r_squared:.4f}, '
          f'shadowing {fit.residual_std_db:.2f} dB', file=sys.stderr)
    if options.output is None:
        sys.stdout.write(text)
    else:
        print(f'fit: wrote {options.output}'
              + (f' and {options.png}' if options.png else ''), file=sys.stderr)
    return 0


def _node_names(text: str) -> list[str]:
    """Return the names of --nodes; none, or one ROS would not take, is an error."""
    nodes = [n.strip() for n in text.split(',') if n.strip()]
    if not nodes:
        raise CommsModelError(f'--nodes {text!r} names no node (e.g. comms_model,ncds_driver)')
    for node in nodes:
        if not _NODE_NAME.fullmatch(node):
            raise CommsModelError(f'--nodes: {node!r} is not a valid ROS node name (letters, '
                                  'digits and _, not starting with a digit)')
    return nodes


def _write(path: pathlib.Path, write: Callable[[], object]) -> None:
    """Run a write of `path`; an OS error (no such directory, no permission) says which file."""
    try:
        write()
    except OSError as error:
        raise CommsModelError(f'cannot write {path}: {error.strerror or error}') from None


def _left_out(dropped: dict[str, int]) -> str:
    """Return the rows left out, by reason, for the summary and the error message."""
    if not dropped:
        return ''
    return f" (left out: {', '.join(f'{k} {v}' for k, v in sorted(dropped.items()))})"


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of `ros2 run achord_comms_model fit`."""
    return run(list(sys.argv[1:] if args is None else args))


if __name__ == '__main__':
    sys.exit(main())
