"""``bcg model``: modal frequencies, damping ratios and DC gains of the body model."""

from __future__ import annotations

import argparse

from bcg_nodes.cli.common import EXIT_OK, Subparsers, command, model_params, param_option
from bcg_nodes.runtime import to_json

__all__ = ['register']


def register(sub: Subparsers) -> None:
    """Add ``model``."""
    p = command(
        sub,
        'model',
        _model,
        'modal frequencies (Hz), damping ratios and DC gains of the body model',
    )
    param_option(p)
    p.add_argument('--json', action='store_true', help='one JSON object')


def _model(args: argparse.Namespace) -> int:
    from bcg_nodes.core import body

    params = model_params(args.param).body
    m = body.modes(params)
    gains = body.dc_gain(params, ('x5', 'x2'))
    out = {
        'parameters': params.as_dict(),
        'modes': [
            {'frequency_hz': float(f), 'damping_ratio': float(z)}
            for f, z in zip(m.frequency_hz, m.damping_ratio)
        ],
        'dc_gain_m_per_n': {
            'scale_displacement': float(gains[0]),
            'wrist_displacement': float(gains[1]),
        },
    }
    if args.json:
        print(to_json(out))
        return EXIT_OK
    print('5-DOF body + scale model (SI units)')
    print(f'{"mode":>4}  {"frequency (Hz)":>14}  {"damping ratio":>13}')
    for i, mode in enumerate(out['modes'], 1):
        print(f'{i:>4}  {mode["frequency_hz"]:>14.3f}  {mode["damping_ratio"]:>13.4f}')
    print(
        f'DC gain, scale displacement x5 per newton: {gains[0]:.4e} m/N  (1/k5 = '
        f'{1 / params.k5:.4e})'
    )
    print(f'DC gain, wrist displacement x2 per newton: {gains[1]:.4e} m/N')
    return EXIT_OK
