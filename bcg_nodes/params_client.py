"""Another process's node parameters, through rclpy's parameter services (``bcg param``).

:class:`ParamClient` joins a DDS domain as a hidden node (``_bcg_param_<pid>``, left out of
node lists; :class:`~bcg_nodes.participant.HiddenParticipant`), finds a node by name
(:meth:`ParamClient.resolve`: ``/body``, ``body``, or ``body`` under a namespace:
``/subj01/body``) and lists, describes, gets and sets its
parameters with :class:`rclpy.parameter_client.AsyncParameterClient`. A value given as text
is read as YAML, as ``--ros-args -p`` reads it; an integer for a double parameter is taken as
that double (``m1 10`` means 10 kg, as the nodes take ``-p m1:=10``). A refused update raises
:class:`~bcg_nodes.core.errors.ParameterError` with the node's reason (a check, a read-only
parameter, the wrong type), an unknown name names the closest one, an absent node names the
nodes there. :func:`dump_yaml` writes parameters in the ``ros2 param dump`` layout that
``--ros-args --params-file`` loads. Values are the nodes' own, SI.
"""

from __future__ import annotations

import difflib
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import get_parameter_value, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.participant import HiddenParticipant

__all__ = ['ParamClient', 'ParamInfo', 'dump_yaml', 'qualified_name']

DISCOVERY_STEP_S = 0.05
"""How often (s) the graph is looked at while waiting for a node or its services."""
SETTLED_S = 2.0
"""A node not in the graph once the other nodes found have stayed the same this long (s) is
taken as absent (before the timeout; with no node found, the timeout is waited)."""

_TYPE_NAMES = {
    ParameterType.PARAMETER_BOOL: 'bool',
    ParameterType.PARAMETER_INTEGER: 'int',
    ParameterType.PARAMETER_DOUBLE: 'float',
    ParameterType.PARAMETER_STRING: 'str',
    ParameterType.PARAMETER_BYTE_ARRAY: 'bytes',
    ParameterType.PARAMETER_BOOL_ARRAY: 'bool[]',
    ParameterType.PARAMETER_INTEGER_ARRAY: 'int[]',
    ParameterType.PARAMETER_DOUBLE_ARRAY: 'float[]',
    ParameterType.PARAMETER_STRING_ARRAY: 'str[]',
}


@dataclass(frozen=True)
class ParamInfo:
    """A remote parameter as its node describes it: ``type`` (``float``, ``str[]`` ...),
    ``read_only``, ``description`` (units there) and its current ``value``."""

    name: str
    type: str
    read_only: bool
    description: str
    value: Any

    def to_dict(self) -> dict[str, Any]:
        """The record as ``bcg param list --json`` prints it."""
        return {
            'name': self.name,
            'type': self.type,
            'read_only': self.read_only,
            'description': self.description,
            'value': self.value,
        }


def qualified_name(node: str, namespace: str | None = None) -> str:
    """``/body`` as given; ``body`` -> ``/body``, or ``/NS/body`` under ``namespace``."""
    if node.startswith('/'):
        return node
    ns = '/' + namespace.strip('/') if namespace and namespace.strip('/') else ''
    return f'{ns}/{node}'


class ParamClient(HiddenParticipant):
    """A hidden node on DDS domain ``domain_id`` (None: ``$ROS_DOMAIN_ID``) that talks to
    other nodes' parameter services; each call waits at most ``timeout`` s (TimeoutError).
    Use as a context manager (it leaves the graph at the end)."""

    def __init__(self, domain_id: int | None = None, *, timeout: float = 5.0) -> None:
        super().__init__('param', domain_id)
        self.timeout = timeout
        self._clients: dict[str, AsyncParameterClient] = {}

    # -- the graph --------------------------------------------------------------------------

    def nodes(self) -> list[str]:
        """The nodes visible now (fully qualified names, hidden ones left out), sorted."""
        found = set()
        for name, ns in self.node.get_node_names_and_namespaces():
            if not name.startswith('_'):
                found.add(f'{ns.rstrip("/")}/{name}')
        return sorted(found)

    def resolve(self, node: str, namespace: str | None = None) -> str:
        """The fully qualified name of ``node`` once it is in the graph (waiting for discovery
        up to the timeout, or :data:`SETTLED_S` once the nodes found stop changing).

        Raises:
            InputError: it did not appear; the message names the nodes that are there.
        """
        want = qualified_name(node, namespace)
        now = time.monotonic
        deadline = now() + self.timeout
        seen, since = [], now()
        while want not in (there := self.nodes()):
            if there != seen:
                seen, since = there, now()
            if now() >= deadline or (there and now() - since >= SETTLED_S):
                base = want.rsplit('/', 1)[-1]  # the same node under another namespace
                same = [n for n in there if n.rsplit('/', 1)[-1] == base]
                close = same or difflib.get_close_matches(want, there, n=1)
                hint = f' (did you mean {close[0]}?)' if close else ''
                listed = ', '.join(there) if there else 'none'
                raise InputError(
                    f'no node {want} on DDS domain {self.context.get_domain_id()}{hint}; '
                    f'the nodes there: {listed}'
                )
            time.sleep(DISCOVERY_STEP_S)
        return want

    # -- parameters -------------------------------------------------------------------------

    def names(self, node: str) -> list[str]:
        """Every parameter ``node`` (fully qualified) declares, sorted."""
        response = self._call(node, lambda c: c.list_parameters())
        return sorted(response.result.names)

    def describe(self, node: str, names: Sequence[str] | None = None) -> list[ParamInfo]:
        """``names`` (default: all) of ``node``: type, read-only, description and value.

        Raises:
            ParameterError: a name the node does not have (the closest named).
        """
        known = self.names(node)
        names = list(known if names is None else names)
        for name in names:
            self._check_name(node, name, known)
        described = self._call(node, lambda c: c.describe_parameters(names)).descriptors
        values = self._call(node, lambda c: c.get_parameters(names)).values
        return [
            ParamInfo(
                name=d.name,
                type=_TYPE_NAMES.get(d.type, 'unset'),
                read_only=bool(d.read_only),
                description=d.description,
                value=parameter_value_to_python(v),
            )
            for d, v in zip(described, values)
        ]

    def get(self, node: str, name: str) -> Any:
        """The current value of parameter ``name`` of ``node`` (ParameterError if unknown)."""
        return self.describe(node, [name])[0].value

    def set(self, node: str, name: str, text: str) -> Any:
        """Set parameter ``name`` of ``node`` to ``text`` read as YAML; returns the value the
        node now holds.

        Raises:
            ParameterError: the node refused it (its reason), or has no such parameter.
        """
        [info] = self.describe(node, [name])
        value = get_parameter_value(text)
        if info.type == 'float' and value.type == ParameterType.PARAMETER_INTEGER:
            value = get_parameter_value(repr(float(value.integer_value)))
        msg = ParameterMsg(name=name, value=value)
        [result] = self._call(node, lambda c: c.set_parameters([msg])).results
        if not result.successful:
            reason = ' '.join(result.reason.split()) or 'no reason given'
            raise ParameterError(
                f'{node} refused {name} = {text}: {reason} ({name} stays {info.value!r})'
            )
        return self.get(node, name)

    def values(self, node: str) -> dict[str, Any]:
        """Every parameter of ``node`` with its current value, by name (sorted)."""
        return {p.name: p.value for p in self.describe(node)}

    # -- the services -----------------------------------------------------------------------

    def _check_name(self, node: str, name: str, known: Sequence[str]) -> None:
        if name not in known:
            close = difflib.get_close_matches(name, known, n=1)
            hint = f' (did you mean {close[0]}?)' if close else ''
            raise ParameterError(
                f'{node} has no parameter {name}{hint}; its parameters: {", ".join(known)}'
            )

    def _call(self, node: str, request: Any) -> Any:
        """``request(client)``'s future for ``node``, completed (TimeoutError after the
        timeout: the node is there but does not answer)."""
        client = self._clients.get(node)
        if client is None:
            client = self._clients[node] = AsyncParameterClient(self.node, node)
        deadline = time.monotonic() + self.timeout
        while not client.services_are_ready():
            if time.monotonic() >= deadline:
                raise TimeoutError(f'{node} offers no parameter services within {self.timeout:g} s')
            self.executor.spin_once(timeout_sec=DISCOVERY_STEP_S)
        future = request(client)
        self.executor.spin_until_future_complete(
            future, timeout_sec=max(deadline - time.monotonic(), DISCOVERY_STEP_S)
        )
        if not future.done():
            raise TimeoutError(f'{node} did not answer within {self.timeout:g} s')
        return future.result()


def dump_yaml(parameters: Mapping[str, Mapping[str, Any]]) -> str:
    """``{node: {name: value}}`` as ``ros2 param dump`` writes it (``/body: ros__parameters:
    {name: value}``, dotted names nested, sorted), loadable by ``--ros-args --params-file``.
    An empty array is left out (rcl cannot type it and refuses the whole file)."""
    import yaml

    out: dict[str, Any] = {}
    for node, values in parameters.items():
        tree: dict[str, Any] = {}
        for name, value in sorted(values.items()):
            if isinstance(value, list) and not value:
                continue
            *parents, leaf = name.split('.')
            branch = tree
            for part in parents:
                branch = branch.setdefault(part, {})
            branch[leaf] = value
        out[node] = {'ros__parameters': tree}
    return yaml.safe_dump(out, default_flow_style=False, sort_keys=False)
