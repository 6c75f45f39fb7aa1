"""Write gradeflow nodes in Python.

A node is a script that declares its contract and hands its body to :func:`run`::

    import numpy as np
    import gradeflow as gf

    contract = (
        gf.Contract("scale", "multiplies an f32 tensor")
        .param(gf.Param.float("factor", default=2.0, help="the multiplier"))
        .input(gf.Port("x", dtype="f32"))
        .output(gf.Port("y", same_as="x"))
    )

    def body(node):
        factor = node.param("factor")
        out = node.output("y")
        for s in node.inputs():
            x = s["x"]                      # read-only numpy view of shared memory
            with out.loan(s.meta, x.shape) as y:
                np.multiply(x, factor, out=y)   # written in place, sent at the end

    if __name__ == "__main__":
        gf.run(contract, body)

and is started by a graph entry ``exec = "scale.py"``. The SDK underneath is the Rust one
(``gradeflow_core::node``): the same handshake, alignment, end of stream, statistics and
contract checks as a Rust node. See docs/python.md.
"""

import sys as _sys

from ._native import (
    ConfigurationError,
    Contract,
    ContractError,
    Error,
    FrameMeta,
    Frames,
    Header,
    Inputs,
    InputSet,
    IoError,
    Loan,
    ModelError,
    Node,
    Output,
    Param,
    Port,
    TransportError,
    flags,
    now_ns,
)
from ._native import run as _run

__all__ = [
    "ConfigurationError",
    "Contract",
    "ContractError",
    "Error",
    "FrameMeta",
    "Frames",
    "Header",
    "Inputs",
    "InputSet",
    "IoError",
    "Loan",
    "ModelError",
    "Node",
    "Output",
    "Param",
    "Port",
    "TransportError",
    "flags",
    "now_ns",
    "run",
]


def run(contract, body, argv=None):
    """Run ``body(node)`` as the node the command line names, then exit.

    ``--contract`` prints the contract instead (which is how ``gradeflow check`` checks
    Python nodes); ``--graph G --node ID``, or the supervisor's environment, name the
    node. ``argv`` replaces ``sys.argv[1:]``. The process exits 0 when the body returns,
    78 on a configuration or contract error (never restarted), else 1; an exception the
    body raises is logged with its traceback.
    """
    code = _run(contract, body, list(_sys.argv[1:] if argv is None else argv))
    _sys.stdout.flush()
    _sys.exit(code)
