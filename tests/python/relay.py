"""A Python node between Rust nodes, for the integration tests (tests/tests/python.rs).

It relays its input to its output: by a loan filled in place (`mode = "loan"`) or by
`publish` of a copy (`mode = "publish"`). Params let a test make it misbehave: raise an
exception at a frame, or publish the wrong dtype or shape; `ticker` runs a second
thread that counts while the node waits for frames, and `hoard` keeps every input view. `report` names a JSON file it
writes at the end: frames seen, and for the first frame where the input array's data and
the loaned output's data lie (the mapping of /proc/self/maps that holds them).
"""

import json
import threading
import time

import numpy as np

import gradeflow as gf

contract = (
    gf.Contract("relay", "relays a tensor, in Python")
    .param(gf.Param.string("mode", default="loan", one_of=["loan", "publish"], help="how the output is written"))
    .param(gf.Param.int("fail_at", default=-1, help="raise an exception at the first frame from this id on (-1: never)"))
    .param(gf.Param.int("fail_epochs", default=1, help="only the first N incarnations fail"))
    .param(gf.Param.string("wrong", default="", one_of=["", "dtype", "shape"], help="publish the wrong dtype or shape"))
    .param(gf.Param.string("report", default="", help="write what the node saw here (JSON)"))
    .param(gf.Param.bool("ticker", default=False, help="count in a second thread while the node runs"))
    .param(gf.Param.bool("hoard", default=False, help="keep every input view (a misuse, on purpose)"))
    .input(gf.Port("x"))
    .output(gf.Port("y", same_as="x"))
)


def mapping_of(address):
    """The /proc/self/maps line whose range holds `address`."""
    with open("/proc/self/maps") as maps:
        for line in maps:
            lo, hi = (int(a, 16) for a in line.split()[0].split("-"))
            if lo <= address < hi:
                return line.split(maxsplit=5)[5].strip() if len(line.split()) > 5 else ""
    return None


def body(node):
    mode, fail_at, wrong = node.param("mode"), node.param("fail_at"), node.param("wrong")
    fail = fail_at >= 0 and node.epoch < node.param("fail_epochs")
    out = node.output("y")
    seen, first, hoard = 0, None, []
    ticks, done = [0], threading.Event()

    def tick():
        while not done.is_set():
            ticks[0] += 1
            time.sleep(0.001)

    ticker = threading.Thread(target=tick) if node.param("ticker") else None
    started = time.monotonic()
    if ticker:
        ticker.start()
    for s in node.inputs():
        x = s["x"]
        if node.param("hoard"):
            hoard.append(x)
        if fail and s.frame_id >= fail_at:
            raise ValueError(f"relay was told to fail at frame {fail_at}")
        if wrong == "dtype":
            out.publish(s.meta, x.astype(np.float64))
        elif wrong == "shape":
            out.publish(s.meta, x.reshape(-1)[:-1].copy())
        elif mode == "publish":
            out.publish(s.meta, x)
        else:
            with out.loan(s.meta, x.shape) as y:
                y[...] = x
                if first is None:
                    first = {
                        "input": mapping_of(x.ctypes.data),
                        "input_writeable": bool(x.flags.writeable),
                        "input_owns_data": bool(x.flags.owndata),
                        "output": mapping_of(y.ctypes.data),
                        "bytes": int(x.nbytes),
                    }
        seen += 1
    done.set()
    if ticker:
        ticker.join()
    if node.param("report"):
        report = {"frames": seen, "first": first, "epoch": node.epoch}
        report.update(ticks=ticks[0], seconds=time.monotonic() - started)
        with open(node.param("report"), "w") as f:
            json.dump(report, f)


if __name__ == "__main__":
    gf.run(contract, body)
