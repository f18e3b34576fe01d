"""``bcg param list|get|set|dump``: a live node's parameters, as ``ros2 param`` does.

Which graph, as ``bcg monitor`` joins one: ``$ROS_DOMAIN_ID`` (``bcg node`` processes),
``--domain N``, or ``--run ID|latest`` (the domain a run took for itself: ``bcg up``,
``bcg replay``). NODE is ``/body``, ``body``, or ``body`` with ``--namespace subj01``
(``/subj01/body``). VALUE is read as YAML, as ``-p`` reads it. Exit codes: 0 done; 1 the
node is not there (the line names the nodes that are), has no such parameter (the closest
named) or refused the value (its reason: a check such as a negative mass, a read-only
parameter, the wrong type), the old value kept; 2 usage; 4 ``--timeout``: the node did not
answer in time (one line). ``--json`` prints one JSON object on stdout and nothing else.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from bcg_nodes.cli.common import EXIT_INCOMPLETE, EXIT_OK, Subparsers, command, join_options
from bcg_nodes.runtime import to_json

__all__ = ['register']


def register(sub: Subparsers) -> None:
    """Add ``param`` with ``list``, ``get``, ``set`` and ``dump``."""
    top = command(
        sub,
        'param',
        lambda args: EXIT_OK,
        "a live node's parameters: list, get, set, dump (as ros2 param; SI values)",
    )
    actions = top.add_subparsers(dest='param_command', required=True, metavar='ACTION')
    for name, run, help_ in (
        ('list', _list, 'the parameters of NODE, with type, read-only flag and value'),
        ('get', _get, 'the value of parameter NAME of NODE'),
        ('set', _set, 'set parameter NAME of NODE to VALUE (YAML, as -p): the node checks it'),
        ('dump', _dump, 'every parameter of NODE as a params file (ros2 param dump layout)'),
    ):
        p = actions.add_parser(name, help=help_, description=help_)
        p.set_defaults(run=lambda args, run=run: _joined(args, run))
        p.add_argument('node', metavar='NODE', help='/body, body, or body with --namespace NS')
        if name in ('get', 'set'):
            p.add_argument('name', metavar='NAME', help='parameter name, e.g. m1')
        if name == 'set':
            p.add_argument('value', metavar='VALUE', help='new value as YAML, e.g. 12.5')
        if name == 'dump':
            p.add_argument('--out', metavar='FILE.yaml', help='write the file (default: stdout)')
            p.add_argument('--overwrite', action='store_true', help='replace an existing FILE')
        p.add_argument('--json', action='store_true', help='one JSON object on stdout')
        p.add_argument('--namespace', metavar='NS', help="the subject's namespace of NODE")
        p.add_argument(
            '--timeout',
            type=float,
            default=5.0,
            metavar='S',
            help='wait at most S s for the node and each answer (default %(default)s): '
            'a node that is not there is exit 1, one that does not answer exit 4',
        )
        join_options(p)


def _joined(args: argparse.Namespace, job: Any) -> int:
    """``job(client, node, args)`` on the graph; ``--timeout``: one line and exit 4."""
    from bcg_nodes.params_client import ParamClient
    from bcg_nodes.topic_tools import join

    with ParamClient(join(args.domain, args.run_id)[0], timeout=args.timeout) as client:
        try:
            node = client.resolve(args.node, args.namespace)
            return job(client, node, args)
        except TimeoutError as exc:
            print(f'bcg param {args.param_command}: stopped by --timeout: {exc}', file=sys.stderr)
            return EXIT_INCOMPLETE


def _list(client: Any, node: str, args: argparse.Namespace) -> int:
    params = client.describe(node)
    if args.json:
        print(to_json({'node': node, 'parameters': [p.to_dict() for p in params]}))
        return EXIT_OK
    width = max((len(p.name) for p in params), default=0)
    for p in params:
        flag = ', read-only' if p.read_only else ''
        print(f'{p.name:{width}s}  {p.value!r}  ({p.type}{flag})')
    return EXIT_OK


def _get(client: Any, node: str, args: argparse.Namespace) -> int:
    value = client.get(node, args.name)
    print(to_json({'node': node, 'name': args.name, 'value': value}) if args.json else value)
    return EXIT_OK


def _set(client: Any, node: str, args: argparse.Namespace) -> int:
    old = client.get(node, args.name)
    value = client.set(node, args.name, args.value)
    if args.json:
        print(to_json({'node': node, 'name': args.name, 'value': value, 'old_value': old}))
    else:
        print(f'{node} {args.name}: {old!r} -> {value!r}')
    return EXIT_OK


def _dump(client: Any, node: str, args: argparse.Namespace) -> int:
    import bcg_msgs_py as bm
    from bcg_nodes.params_client import dump_yaml

    values = client.values(node)
    text = dump_yaml({node: values})
    if args.out:
        bm.write_file_output(args.out, text, overwrite=args.overwrite)
    if args.json:
        print(to_json({'node': node, 'parameters': values, 'out': args.out}))
    elif args.out:
        print(f'wrote {args.out}: {len(values)} parameters of {node}', file=sys.stderr)
    else:
        print(text, end='')
    return EXIT_OK
