"""The output rule for a table file (bcg_msgs_py.output.write_file_output): never the input,
an existing file replaced only when asked, never a symbolic link, whole or not at all."""

from __future__ import annotations

import pytest

import bcg_msgs_py as bm

pytestmark = pytest.mark.unit


def _hidden(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.startswith('.'))


def test_a_table_file_is_replaced_only_when_asked(tmp_path):
    out = tmp_path / 'sub' / 'beats.csv'
    assert bm.write_file_output(out, 'a,b\n1,2\n') == out
    assert out.read_text(encoding='utf-8') == 'a,b\n1,2\n'
    with pytest.raises(bm.BagError, match='already exists.*--overwrite'):
        bm.write_file_output(out, 'new\n')
    with pytest.raises(bm.BagError, match='already exists'):
        bm.check_file_output(out, overwrite=False)
    assert out.read_text(encoding='utf-8') == 'a,b\n1,2\n'
    bm.write_file_output(out, 'new\n', overwrite=True)
    assert out.read_text(encoding='utf-8') == 'new\n'
    assert _hidden(out.parent) == []
    assert bm.check_file_output(out) == out  # figures (overwrite not given): rule 3 only


def test_never_the_input_a_directory_or_a_link(tmp_path):
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'metadata.yaml').write_text('x\n', encoding='utf-8')
    with pytest.raises(bm.BagError, match='is inside the input'):
        bm.write_file_output(bag / 'beats.csv', 'x\n', inputs=[bag])
    with pytest.raises(bm.BagError, match='is the input'):
        bm.write_file_output(
            bag / 'metadata.yaml', 'x\n', overwrite=True, inputs=[bag / 'metadata.yaml']
        )
    with pytest.raises(bm.BagError, match='is a directory'):
        bm.write_file_output(bag, 'x\n', overwrite=True)
    link = tmp_path / 'link.csv'
    link.symlink_to(bag / 'metadata.yaml')
    with pytest.raises(bm.BagError, match='symbolic link'):
        bm.write_file_output(link, 'x\n', overwrite=True)
    assert (bag / 'metadata.yaml').read_text(encoding='utf-8') == 'x\n'
    assert not (bag / 'beats.csv').exists()


def test_a_failed_write_keeps_the_old_file_and_leaves_no_partial(tmp_path):
    out = tmp_path / 'beats.csv'
    out.write_text('old\n', encoding='utf-8')
    with pytest.raises(UnicodeEncodeError):
        bm.write_file_output(out, 'half \udc80 written\n', overwrite=True)  # not encodable
    assert out.read_text(encoding='utf-8') == 'old\n'
    assert _hidden(tmp_path) == []
