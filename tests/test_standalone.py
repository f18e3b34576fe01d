"""The repository stands alone: a fresh clone holds everything its files point at.

No tracked text file names design notes that live outside the repository, a sibling
directory, or an absolute path of the machine it was written on; every relative link in the
README and docs/*.md leads to a tracked file.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest
from helpers import ROOT

pytestmark = pytest.mark.cli  # runs git

# Built from pieces so that this file does not match itself.
FORBIDDEN = {
    'the design notes outside the repository': re.compile(re.escape('DESIGN' + '.md')),
    'a sibling directory of the checkout': re.compile(re.escape('..' + '/shared')),
    'an absolute path of the machine': re.compile(r'(?<![\w.~-])/' + 'work/'),
}
DATA_SUFFIXES = {'.mcap', '.dat', '.png', '.jpg', '.pdf', '.gz', '.zst', '.npz', '.npy'}
LINK = re.compile(r'!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+"[^"]*")?\s*\)')
FENCE = re.compile(r'^(```|~~~).*?^\1', re.S | re.M)


def tracked() -> list[str]:
    if shutil.which('git') is None or not (ROOT / '.git').exists():
        pytest.skip('not a git checkout')
    out = subprocess.run(
        ['git', 'ls-files', '-z'], cwd=ROOT, capture_output=True, check=True
    ).stdout
    return [p for p in out.decode().split('\0') if p]


def text_files(paths: list[str]) -> dict[str, str]:
    """The tracked files that are text (no data suffix, no NUL byte), with their text."""
    out = {}
    for rel in paths:
        path = ROOT / rel
        if path.suffix.lower() in DATA_SUFFIXES or not path.is_file():
            continue
        data = path.read_bytes()
        if b'\0' in data[:8192]:
            continue
        out[rel] = data.decode('utf-8', errors='replace')
    return out


def test_no_tracked_file_points_outside_the_repository():
    found = []
    for rel, text in text_files(tracked()).items():
        for what, pattern in FORBIDDEN.items():
            for m in pattern.finditer(text):
                line = text.count('\n', 0, m.start()) + 1
                found.append(f'{rel}:{line}: {what}')
    assert not found, '\n'.join(found)


def test_markdown_links_resolve_to_tracked_files():
    files = tracked()
    known = set(files) | {str(Path(f).parent) for f in files}
    for f in files:  # every directory holding a tracked file
        parts = Path(f).parts
        known.update(str(Path(*parts[:i])) for i in range(1, len(parts)))
    docs = ['README.md', *sorted(f for f in files if re.fullmatch(r'docs/[^/]+\.md', f))]
    assert len(docs) >= 4, docs  # README.md and docs/*.md
    broken, links = [], 0
    for doc in docs:
        text = FENCE.sub('', (ROOT / doc).read_text(encoding='utf-8'))
        for m in LINK.finditer(text):
            target = m.group(1)
            if re.match(r'[a-z][a-z0-9+.-]*:', target, re.I) or target.startswith('#'):
                continue  # a URL or an anchor in the same page
            links += 1
            path = target.split('#', 1)[0]
            resolved = (ROOT / doc).parent / path
            try:
                rel = resolved.resolve().relative_to(ROOT.resolve())
            except ValueError:
                broken.append(f'{doc}: {target} (outside the repository)')
                continue
            if str(rel) not in known:
                broken.append(f'{doc}: {target} (no tracked file {rel})')
    assert links > 0
    assert not broken, '\n'.join(broken)
