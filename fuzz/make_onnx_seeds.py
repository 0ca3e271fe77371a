"""Write the generated seeds of fuzz/corpus/onnx_model/ (the others there are copies of
../shared/reference/ops/<case>/model.onnx). Run with the venv's python:

    .venv/bin/python fuzz/make_onnx_seeds.py

Small models that reach the parts of the readers the single-op fixtures do not: initializers in
raw_data and in float_data/int64_data, a Constant node's tensor attribute, symbolic dims,
metadata, a model-local function body, and a subgraph (If)."""
import os

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "corpus", "onnx_model")


def save(name, graph, functions=(), opsets=(("", 17),), meta=None):
    m = helper.make_model(
        graph,
        opset_imports=[helper.make_opsetid(d, v) for d, v in opsets],
        functions=list(functions),
        producer_name="dafc-fuzz-seed",
        ir_version=8,
    )
    for k, v in (meta or {}).items():
        m.metadata_props.add(key=k, value=v)
    onnx.checker.check_model(m, full_check=True)
    with open(os.path.join(OUT, name), "wb") as f:
        f.write(m.SerializeToString())


def conv_net():
    # Conv (raw_data weight, float_data bias) -> Relu -> Add(Constant) -> Reshape(int64 shape)
    w = numpy_helper.from_array(np.arange(2 * 3 * 3 * 3, dtype=np.float32).reshape(2, 3, 3, 3) / 50, "w")
    b = helper.make_tensor("b", TensorProto.FLOAT, [2], [0.5, -0.5])
    shape = helper.make_tensor("shape", TensorProto.INT64, [3], [1, 2, -1])
    nodes = [
        helper.make_node("Conv", ["x", "w", "b"], ["c"], name="conv", pads=[1, 1, 1, 1]),
        helper.make_node("Relu", ["c"], ["r"], name="relu"),
        helper.make_node("Constant", [], ["k"], name="k",
                         value=helper.make_tensor("kv", TensorProto.FLOAT, [1], [0.25])),
        helper.make_node("Add", ["r", "k"], ["a"], name="add"),
        helper.make_node("Reshape", ["a", "shape"], ["y"], name="reshape"),
    ]
    g = helper.make_graph(
        nodes, "conv_net",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3, "H", "W"])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 2, None])],
        initializer=[w, b, shape],
    )
    save("conv_relu_reshape_dynamic.onnx", g,
         meta={"dafc.variant": "seed", "dafc.size_multiple": "4", "dafc.min_size": "8"})


def custom_with_body():
    # a Correlation1D node of ai.dafstereo with a (toy) model-local function body
    body = helper.make_function(
        "ai.dafstereo", "Correlation1D", ["Left", "Right"], ["Y"],
        [helper.make_node("Mul", ["Left", "Right"], ["P"]),
         helper.make_node("ReduceMean", ["P"], ["Y"], keepdims=1, axes=[1])],
        opset_imports=[helper.make_opsetid("", 17)],
        attributes=["max_disparity"],
    )
    g = helper.make_graph(
        [helper.make_node("Correlation1D", ["L", "R"], ["Y"], name="corr", domain="ai.dafstereo",
                          max_disparity=4)],
        "custom_with_body",
        [helper.make_tensor_value_info("L", TensorProto.FLOAT, [1, 4, 5, 7]),
         helper.make_tensor_value_info("R", TensorProto.FLOAT, [1, 4, 5, 7])],
        [helper.make_tensor_value_info("Y", TensorProto.FLOAT, None)],
    )
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 17), helper.make_opsetid("ai.dafstereo", 1)],
                          functions=[body], ir_version=8)
    with open(os.path.join(OUT, "custom_corr1d_with_body.onnx"), "wb") as f:
        f.write(m.SerializeToString())


def with_if():
    then_g = helper.make_graph([helper.make_node("Identity", ["x"], ["t"])], "then", [],
                               [helper.make_tensor_value_info("t", TensorProto.FLOAT, [2])])
    else_g = helper.make_graph([helper.make_node("Neg", ["x"], ["e"])], "else", [],
                               [helper.make_tensor_value_info("e", TensorProto.FLOAT, [2])])
    g = helper.make_graph(
        [helper.make_node("If", ["c"], ["y"], name="if", then_branch=then_g, else_branch=else_g)],
        "with_if",
        [helper.make_tensor_value_info("c", TensorProto.BOOL, []),
         helper.make_tensor_value_info("x", TensorProto.FLOAT, [2])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [2])],
    )
    save("if_subgraph.onnx", g)


if __name__ == "__main__":
    os.makedirs(OUT, exist_ok=True)
    conv_net()
    custom_with_body()
    with_if()
    print("wrote", sorted(os.listdir(OUT)))
