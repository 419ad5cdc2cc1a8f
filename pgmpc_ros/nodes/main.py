# Copyright 2026 pgmpc_ros authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
The ``main`` of every node of the package: :func:`run_node`.

A node's executable is ``sys.exit(run_node(NodeClass, 'executable_name', args))``. What
every one of them does the same way:

* bad input is one line on stderr and exit status 2, never a traceback: arguments rcl
  refuses (a ``--params-file`` that is missing or no YAML, :func:`init_rclpy`) and a bad
  parameter value or combination (:func:`config_errors`, raised by the constructor);
* Ctrl-C (SIGINT) or SIGTERM ends the process quietly (:func:`until_shutdown`), also while
  the node is still being built (exit status 130 then), also when it broke off an import
  there (:func:`interrupted`);
* the node is spun by :func:`~pgmpc_ros.nodes.spinning.make_executor`'s executor and
  destroyed, and rclpy shut down, however the spin ends, also through a second Ctrl-C
  (:func:`close_quietly`).

A node that ends on its own (the plant) has a ``finished`` future: it is spun until that
is done and then ``flush()`` waits until its last messages are acknowledged; its status
is 0 when it finished, 130 when it was stopped before. Any other node spins until it is
stopped, status 0.
"""

import sys
from typing import List, Optional, Sequence

from pgmpc_ros.nodes import params_file
from pgmpc_ros.nodes.parameters import NodeConfigError
from pgmpc_ros.nodes.spinning import make_executor, until_shutdown

#: Exit status of bad input (arguments, parameters).
USAGE_STATUS = 2
#: Exit status of a node stopped (Ctrl-C, SIGTERM) before it was built or finished.
STOPPED_STATUS = 130


def init_rclpy(program: str, args: Optional[Sequence[str]] = None) -> bool:
    """
    Call ``rclpy.init(args=args)``; on arguments rcl refuses, print one line and return False.

    rcl reads ``--ros-args`` in ``init``: a ``--params-file`` that is missing or not YAML
    fails there, before any node exists, with an ``RCLError`` whose text ends in the C
    source locations.

    Parameters
    ----------
    program : str
        The executable's name, the start of the line.
    args : list of str, optional
        The command line (``sys.argv`` when None).

    Returns
    -------
    bool
        True when rclpy is initialised.

    """
    import rclpy
    from rclpy.impl.implementation_singleton import rclpy_implementation

    try:
        rclpy.init(args=args)
    except rclpy_implementation.RCLError as exc:
        print(f'{program}: error: {_first_line(exc)}', file=sys.stderr)
        return False
    except rclpy_implementation.UnknownROSArgsError as exc:
        print(f'{program}: error: unknown ROS arguments {_first_line(exc)} (see --help, '
              'and ros2 run --help for --ros-args)', file=sys.stderr)
        return False
    return True


def wants_help(args: Sequence[str]) -> bool:
    """Return whether a command line asks for ``--help`` or ``-h`` (also after --ros-args)."""
    return any(arg in ('--help', '-h') for arg in list(args)[1:])


def help_text(program: str) -> str:
    """Return a node executable's ``--help``: usage and its parameter table (the README's)."""
    from pgmpc_ros.nodes import reference
    lines = [f'usage: {program} [--ros-args [-p NAME:=VALUE] [--params-file FILE] '
             '[-r __ns:=/SITE] ...]', '']
    specs = dict(reference.node_specs()).get(program)
    if specs is None:
        lines.append(f'{program}: see the README (Bags) for its parameters.')
    else:
        lines += [f'{program} parameters (-p NAME:=VALUE; a DOUBLE needs a decimal point):', '',
                  reference.parameter_table(specs)]
    return '\n'.join(lines)


def checked_params_files(program: str, args: Sequence[str]) -> Optional[List[dict]]:
    """Return the ``--params-file`` contents of ``args``; None (one line printed) if refused."""
    files = []
    for path in params_file.params_files(args):
        try:
            files.append(params_file.load(path))
        except params_file.ParamsFileError as exc:
            if 'cannot read' in str(exc) or 'is not YAML' in str(exc):
                continue            # rcl reports these in init, with its own words
            print(f'{program}: error: {exc}', file=sys.stderr)
            return None
    return files


def warn_unknown_parameters(node, files: Sequence[dict]) -> None:
    """Log one WARN naming the params-file keys for this node that it does not declare."""
    fqn = node.get_fully_qualified_name()
    declared = set(node.list_parameters([], 0).names)
    unknown = sorted({key for data in files
                      for key in params_file.unknown_keys(
                          params_file.node_parameters(data, fqn), declared)})
    if unknown:
        node.get_logger().warning(f'params file sets parameters {fqn} does not have, '
                                  f'ignored: {", ".join(unknown)}')


def config_errors() -> tuple:
    """Return the exceptions of a node's constructor that mean bad parameters (exit 2)."""
    from pgmpc_ros.bags import BagError
    from rclpy.exceptions import NameValidationException, ParameterException
    return (NodeConfigError, BagError, ParameterException, NameValidationException)


def interrupted(exc: BaseException) -> bool:
    """
    Return whether ``exc`` was caused by a Ctrl-C (a ``KeyboardInterrupt`` in its chain).

    A Ctrl-C while a node is built can land in the import of a compiled module (the solver
    loads scipy on its first use), whose failed initialisation is re-raised as an
    ``ImportError`` from the ``KeyboardInterrupt``.
    """
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def _first_line(exc: BaseException) -> str:
    """Return the first line of an error's text, without rcl's C source locations."""
    text = str(exc).split(', at /')[0].strip()
    return text.splitlines()[0] if text else type(exc).__name__


def run_node(node_class, program: str, args: Optional[Sequence[str]] = None) -> int:
    """
    Run one node of ``node_class`` until it finishes or is stopped; return the exit status.

    Parameters
    ----------
    node_class : type
        A ``rclpy.node.Node`` subclass built with no arguments (its parameters come from
        the command line).
    program : str
        The executable's name, the start of an error line.
    args : list of str, optional
        The command line (``sys.argv`` when None).

    Returns
    -------
    int
        0, :data:`USAGE_STATUS` or :data:`STOPPED_STATUS` (see the module docstring).

    """
    import rclpy
    argv = list(sys.argv if args is None else args)
    if wants_help(argv):
        print(help_text(program))
        return 0
    files = checked_params_files(program, argv)
    if files is None or not init_rclpy(program, args):
        return USAGE_STATUS
    node = executor = None
    try:
        try:
            with until_shutdown(rclpy.get_default_context()):
                node = node_class()
                warn_unknown_parameters(node, files)
        except config_errors() as exc:
            print(f'{program}: error: {_first_line(exc)}', file=sys.stderr)
            return USAGE_STATUS
        except Exception as exc:  # noqa: B902 - whatever the Ctrl-C broke off
            if not interrupted(exc):
                raise
            return STOPPED_STATUS
        status = stopped_status(node)
        if node is None:        # Ctrl-C or SIGTERM while the node was being built
            return status
        with until_shutdown(node.context):      # also a Ctrl-C before the spin starts
            executor = make_executor(node.context)
            executor.add_node(node)
            status = _spin(node, executor)
        return status
    except KeyboardInterrupt:   # a Ctrl-C between two guarded sections, outside both
        return stopped_status(node)
    finally:
        close_quietly(node, executor)


def stopped_status(node) -> int:
    """
    Return the exit status of a process stopped before its spin ended.

    As a stop during the spin: 0 for a node that runs until stopped, :data:`STOPPED_STATUS`
    for a node that ends on its own (``finished``) or was not built yet.
    """
    if node is None or getattr(node, 'finished', None) is not None:
        return STOPPED_STATUS
    return 0


def close_quietly(node, executor) -> None:
    """
    Shut ``executor`` down, destroy ``node`` and shut rclpy down, through any Ctrl-C.

    A second Ctrl-C, or the first one when Python runs its handler only after the spin
    has ended, raises ``KeyboardInterrupt`` in the middle of the clean-up: each step still
    runs, and the process ends without a traceback.
    """
    import rclpy
    steps = [rclpy.try_shutdown]
    if node is not None:
        steps.insert(0, node.destroy_node)
    if executor is not None:
        steps.insert(0, executor.shutdown)
    for step in steps:
        try:
            step()
        except KeyboardInterrupt:
            continue


def _spin(node, executor) -> int:
    """
    Spin ``node`` until it finishes (``finished``) or the context is shut down.

    The spin returns every half second to look at the context: rclpy 7's
    ``EventsExecutor.spin()`` does not end when a signal shuts the context down.
    """
    from rclpy.task import Future
    finished = getattr(node, 'finished', None)
    until = finished if finished is not None else Future()
    with until_shutdown(node.context):
        while node.context.ok() and not until.done():
            executor.spin_until_future_complete(until, timeout_sec=0.5)
        if finished is not None and finished.done():
            node.flush()
    return 0 if finished is None or finished.done() else STOPPED_STATUS
