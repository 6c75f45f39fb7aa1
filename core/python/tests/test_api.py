"""The Python package's API without a graph: contracts, params, errors and the node's
command line. The nodes themselves run in graphs in tests/tests/python.rs."""

import json
import subprocess
import sys
import textwrap

import pytest

import gradeflow as gf


def node_script(tmp_path, body):
    path = tmp_path / "node.py"
    path.write_text(textwrap.dedent(body))
    return path


def test_a_contract_is_the_rust_sdks_contract():
    c = (
        gf.Contract("scale", "multiplies")
        .param(gf.Param.float("factor", default=2.0, help="the multiplier", above=0.0))
        .param(gf.Param.string("mode", default="a", one_of=["a", "b"]))
        .input(gf.Port("x", dtype=["f32", "f64"], shape=["H", 3]))
        .output(gf.Port("y", same_as="x"))
    )
    d = json.loads(c.to_json())
    assert d["kind"] == "scale"
    assert [p["name"] for p in d["params"]] == ["factor", "mode"]
    factor = d["params"][0]
    assert factor["kind"] == "float" and factor["default"] == 2.0 and factor["help"] == "the multiplier"
    assert factor["min"] == {"value": 0.0, "inclusive": False}
    assert d["params"][1]["one_of"] == ["a", "b"]
    assert d["inputs"][0]["shape"] == ["H", 3]
    assert d["outputs"][0]["same_as"] == "x"


def test_a_builder_call_returns_a_new_contract():
    base = gf.Contract("k", "s")
    with_input = base.input(gf.Port("x"))
    assert json.loads(base.to_json())["inputs"] == []
    assert [p["name"] for p in json.loads(with_input.to_json())["inputs"]] == ["x"]


@pytest.mark.parametrize(
    "make, error",
    [
        (lambda: gf.Port("x", dtype="f16"), ValueError),
        (lambda: gf.Port("x", shape=[1.5]), TypeError),
        (lambda: gf.Param.float("f", maximum=2.0), TypeError),
        (lambda: gf.Param.int("n", min="low"), ValueError),
        (lambda: gf.Param.table("t", default=object()), ValueError),
    ],
)
def test_bad_declarations_are_refused_at_once(make, error):
    with pytest.raises(error):
        make()


def test_error_classes_are_kinds_of_one_error():
    for cls in [gf.ConfigurationError, gf.ContractError, gf.TransportError, gf.IoError, gf.ModelError]:
        assert issubclass(cls, gf.Error)
    assert issubclass(gf.Error, Exception)


def test_frame_meta_defaults_to_acquired_now():
    before = gf.now_ns()
    m = gf.FrameMeta(7)
    assert m.frame_id == 7 and m.flags == 0 and before <= m.acq_time_ns <= gf.now_ns()
    assert gf.FrameMeta(1, acq_time_ns=5, flags=gf.flags.DEGRADED).flags == gf.flags.DEGRADED


def test_a_node_answers_contract_on_its_command_line(tmp_path):
    script = node_script(
        tmp_path,
        """
        import gradeflow as gf
        c = gf.Contract("probe", "answers --contract").output(gf.Port("out", dtype="u8", shape=[4]))
        gf.run(c, lambda node: None)
        """,
    )
    out = subprocess.run([sys.executable, script, "--contract"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["outputs"][0]["shape"] == [4]


def test_a_node_without_a_graph_is_a_configuration_error(tmp_path):
    script = node_script(
        tmp_path,
        """
        import gradeflow as gf
        gf.run(gf.Contract("probe", "no graph"), lambda node: None)
        """,
    )
    env = {"PATH": "/usr/bin:/bin"}
    out = subprocess.run([sys.executable, script], capture_output=True, text=True, env=env)
    assert out.returncode == 78, out
    assert "no graph file" in out.stderr
