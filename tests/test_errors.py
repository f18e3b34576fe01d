"""The project's errors (bcg_nodes.core.errors): a real bad input raising each (LimbBcgError,
the base, through all of them), and how the CLI tells a bad input (one line, exit 1) from a
bug (a traceback, exit 3)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import bcg

import bcg_msgs_py as bm
import bcg_nodes.cli
from bcg_nodes.cli.common import EXIT_BAD_INPUT, EXIT_INTERNAL
from bcg_nodes.core import aorta, body, bp_import, units
from bcg_nodes.core.errors import InputError, LimbBcgError, ParameterError


@pytest.mark.unit
@pytest.mark.parametrize(
    'cls',
    [InputError, ParameterError, bm.BagError, bp_import.BPImportError, units.UnknownUnitError],
)
def test_every_input_error_is_a_project_error_and_a_value_error(cls):
    assert issubclass(cls, InputError)
    assert issubclass(cls, LimbBcgError) and issubclass(cls, ValueError)


@pytest.mark.unit
def test_parameter_error_for_a_bad_parameter_value_or_name():
    with pytest.raises(ParameterError, match='m9'):
        body.BodyParams().replace(m9=1.0)
    with pytest.raises(ParameterError, match='unknown AortaParams'):
        aorta.AortaParams().replace(area_arch=1e-4)
    with pytest.raises(ParameterError, match='unknown output'):
        body.dc_gain(body.BodyParams(), ('x9',))


@pytest.mark.unit
def test_input_error_for_data_that_cannot_be_used():
    p = np.full(10, 1e4)
    p[3] = np.nan
    with pytest.raises(InputError, match='index 3') as caught:
        aorta.force_bcg(p, np.full(10, 1e4), np.full(10, 1e4))
    assert type(caught.value) is InputError


@pytest.mark.unit
def test_the_specific_input_errors(tmp_path):
    with pytest.raises(bm.BagError, match='no such bag'):
        bm.bag_info(tmp_path / 'nothing')
    with pytest.raises(units.UnknownUnitError, match='furlongs'):
        units.to_pa(1.0, 'furlongs')
    csv = tmp_path / 'bp.csv'
    csv.write_text('t,p0\n0.0,80\n0.004,abc\n')
    with pytest.raises(bp_import.BPImportError, match="line 3: column 'p0': 'abc'"):
        bp_import.read_csv(csv, unit='mmHg', time_column='t')


@pytest.mark.unit
def test_cli_bad_input_in_process_is_one_line_exit_1(capsys):
    assert bcg_nodes.cli.main(['model', '--param', 'm9=1']) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.startswith('bcg model: error: ') and "'m9'" in err
    assert err.count('\n') == 1 and 'Traceback' not in err


@pytest.mark.unit
def test_cli_unreadable_file_names_it(tmp_path, capsys):
    missing = tmp_path / 'missing.csv'
    code = bcg_nodes.cli.main(['import', 'csv', str(missing), '--out', str(tmp_path / 'bag')])
    assert code == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert str(missing) in err and err.count('\n') == 1 and 'Traceback' not in err


@pytest.mark.unit
@pytest.mark.parametrize('exc', [TypeError('bad operand'), ValueError('not ours')])
def test_cli_programming_error_is_not_reported_as_bad_input(monkeypatch, capsys, exc):
    """A TypeError, or a ValueError that is not one of the project's errors, is a bug."""

    def broken(*args, **kwargs):
        raise exc

    monkeypatch.setattr(body, 'modes', broken)
    assert bcg_nodes.cli.main(['model']) == EXIT_INTERNAL
    err = capsys.readouterr().err
    assert 'Traceback' in err and 'in broken' in err
    assert (
        f'bcg model: internal error (a bug, not a problem with the input): '
        f'{type(exc).__name__}: {exc}'
    ) in err
    assert 'bcg model: error:' not in err


@pytest.mark.unit
def test_cli_passthrough_programming_error_is_not_bad_input(monkeypatch, capsys):
    from bcg_nodes import recording

    def broken(argv):
        raise KeyError('oops')

    monkeypatch.setattr(recording, 'repair_main', broken)
    assert bcg_nodes.cli.main(['bag', 'repair', 'some.mcap']) == EXIT_INTERNAL
    err = capsys.readouterr().err
    assert 'Traceback' in err and 'bcg bag repair: internal error' in err


@pytest.mark.cli
@pytest.mark.parametrize(
    'args, named',
    [
        (('model', '--param', 'k5=abc'), "'abc' is not a number"),
        (('model', '--param', 'area_ascending=-1'), 'AortaParams.area_ascending'),
        (('echo', 'no/such/bag'), 'no/such/bag: no such bag'),
        (('import', 'csv', 'no/such.csv', '--out', 'no/out'), 'no/such.csv'),
    ],
)
def test_cli_bad_input_exit_1_one_line(args, named, tmp_path):
    done = bcg(*args, cwd=tmp_path)
    assert done.returncode == EXIT_BAD_INPUT, done.stderr
    assert done.stderr.count('\n') == 1 and named in done.stderr, done.stderr
    assert f'bcg {args[0]}: error: ' in done.stderr
