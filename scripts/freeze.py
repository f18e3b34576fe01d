"""Rewrite constraints.txt from the packages pip installed into the running venv.

Usage: .venv/bin/python scripts/freeze.py   (after changing requirements.txt and installing)
Only distributions pip installed are listed: the ROS wheels also register inner
distributions (rclpy, std_msgs, ...) that are not on any index and must not be pinned.
"""

import importlib.metadata as md
from pathlib import Path

rows = sorted(
    {
        f'{d.metadata["Name"]}=={d.version}'
        for d in md.distributions()
        if (d.read_text('INSTALLER') or '').strip() == 'pip'
        and d.metadata['Name'].lower() not in ('pip', 'limb-bcg')
    },
    key=str.lower,
)
out = Path(__file__).resolve().parents[1] / 'constraints.txt'
out.write_text(
    '# Every Python package the venv holds, pinned (written by scripts/freeze.py from a\n'
    '# working venv). Direct requirements are in requirements.txt.\n' + '\n'.join(rows) + '\n'
)
print(f'{out}: {len(rows)} pins')
