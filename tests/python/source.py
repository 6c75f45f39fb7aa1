"""A Python source for the integration tests: a paced counter. Each frame is a u32 [n]
tensor filled with its frame id, written in place into the loaned sample."""

import gradeflow as gf

contract = (
    gf.Contract("counter", "a paced counter, in Python")
    .param(gf.Param.float("rate_hz", default=100.0, min=0.0, help="frames per second (0: as fast as taken)"))
    .param(gf.Param.int("n", default=16, min=1, help="elements per frame"))
    .output(gf.Port("count", dtype="u32", shape=["N"]))
)


def body(node):
    out, n = node.output("count"), node.param("n")
    for meta in node.frames(node.param("rate_hz")):
        with out.loan(meta, [n]) as buf:
            buf[:] = meta.frame_id


if __name__ == "__main__":
    gf.run(contract, body)
