"""Nearest-centre quantisation against a brute-force loop."""

import pytest
import torch

from aom_torch.core.errors import InputError, ModelFileError
from aom_torch.features import Codebook, nearest_centre, quantize


def _loop(x, c):
    return torch.tensor([min(range(len(c)), key=lambda k: float(((xi - c[k]) ** 2).sum())) for xi in x])


@pytest.mark.parametrize("n,d,k", [(1, 1, 1), (17, 3, 5), (300, 8, 64), (257, 36, 100)])
def test_nearest_centre_equals_brute_force_loop(n, d, k):
    g = torch.Generator().manual_seed(n + d + k)
    x = torch.randn(n, d, generator=g, dtype=torch.float64)
    c = torch.randn(k, d, generator=g, dtype=torch.float64)
    assert torch.equal(nearest_centre(x, c), _loop(x, c))
    assert torch.equal(nearest_centre(x, c, chunk=7), _loop(x, c))
    assert torch.equal(nearest_centre(x, c, chunk=None), _loop(x, c))


def test_centres_are_their_own_codes_and_module_equals_function():
    c = torch.randn(50, 4)
    cb = Codebook(c)
    assert torch.equal(cb(c), torch.arange(50))
    x = torch.randn(99, 4)
    assert torch.equal(cb(x), nearest_centre(x, c))
    assert (cb.size, cb.dim) == (50, 4)


def test_empty_input_gives_no_codes():
    assert nearest_centre(torch.zeros(0, 3), torch.rand(4, 3)).shape == (0,)


def test_dimension_mismatch_is_a_model_file_error():
    with pytest.raises(ModelFileError, match="3-d centres but the features are 8-d"):
        nearest_centre(torch.rand(5, 8), torch.rand(4, 3))
    with pytest.raises(InputError, match=r"expected shape \(N, D\)"):
        nearest_centre(torch.rand(5), torch.rand(4, 3))


def _tied_points(k, g):
    c = torch.randn(k, 8, generator=g)
    x = torch.randn(500, 8, generator=g)
    x[:50] = c[torch.randint(0, k, (50,), generator=g)]                              # on a centre
    i = torch.arange(50) % k
    x[50:100] = 0.5 * (c[i] + c[(i + 1) % k])                                       # midpoints: near ties
    return c, x


@pytest.mark.parametrize("block", [quantize.GRAPH_BLOCK, 1])
@pytest.mark.parametrize("k", [2, 100, 300, 1000])
def test_traced_graph_search_equals_float64_brute_force(k, block, monkeypatch):
    # the traced (ONNX) graph loops over blocks of rows (block=1: 64 rows, 8 iterations, the last
    # one short) and finds the best centre by group maxima (K >= 64, padded to groups of 32; one
    # group below); float32 points with exact and near ties must still get the nearest centre
    # by float64 distance, lowest index on exact ties
    monkeypatch.setattr(quantize, "GRAPH_BLOCK", block)
    g = torch.Generator().manual_seed(k)
    c, x = _tied_points(k, g)
    traced = torch.jit.trace(lambda pts: nearest_centre(pts, c, None), (torch.randn(7, 8, generator=g),),
                             check_trace=False)
    d = ((x.double()[:, None, :] - c.double()[None]) ** 2).sum(-1)
    ref = d.argmin(1)                                                 # first index of the minimum
    assert torch.equal(traced(x), ref)
    assert torch.equal(nearest_centre(x, c), ref)


@pytest.mark.parametrize("k", [2, 128, 256, 1000])
def test_cpu_path_equals_general_path_and_float64_on_near_and_exact_ties(k):
    # the eager CPU path (numpy argmax, runner-up by amax, float64 re-decision over the near-best
    # centres only) against the general path (chunk=None) and the float64 brute force, on points
    # at centres, at midpoints (near ties) and with a duplicated centre (exact ties: lowest index)
    g = torch.Generator().manual_seed(k + 1)
    c = torch.randn(k, 8, generator=g)
    c[-1] = c[0]                                                     # exact duplicate of centre 0
    x = torch.randn(3000, 8, generator=g)
    i = torch.arange(400) % k
    x[:400] = 0.5 * (c[i] + c[(i + 1) % k])
    x[400:450] = c[0]
    d = ((x.double()[:, None, :] - c.double()[None]) ** 2).sum(-1)
    ref = d.argmin(1)
    for chunk in (2048, 97):
        assert torch.equal(nearest_centre(x, c, chunk), ref)
    assert torch.equal(nearest_centre(x, c, None), ref)
    assert (nearest_centre(x[400:450], c) == 0).all()


def test_onnx_graph_equals_float64_brute_force_from_0_rows_to_several_blocks(tmp_path, monkeypatch):
    # the exported Loop under onnxruntime: no rows (the loop does not run), one row, and 500 rows in
    # blocks of 64 (a short last block); codes as the float64 nearest centre
    ort = pytest.importorskip("onnxruntime")
    onnx = pytest.importorskip("onnx")
    import warnings

    monkeypatch.setattr(quantize, "GRAPH_BLOCK", 1)
    g = torch.Generator().manual_seed(5)
    c, x = _tied_points(300, g)

    class Graph(torch.nn.Module):
        def forward(self, pts):
            return nearest_centre(pts, c, None)

    path = tmp_path / "q.onnx"
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")
        torch.onnx.export(Graph(), (x[:7],), str(path), dynamo=False, opset_version=17, input_names=["x"],
                          output_names=["codes"], dynamic_axes={"x": {0: "n"}, "codes": {0: "n"}})
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    assert any(n.op_type == "Loop" for n in onnx.load(str(path)).graph.node)
    ref = ((x.double()[:, None, :] - c.double()[None]) ** 2).sum(-1).argmin(1)
    for rows in (x[:0], x[:1], x):
        got = sess.run(None, {"x": rows.numpy()})[0]
        assert got.shape == (rows.shape[0],)
        assert (got == ref[:rows.shape[0]].numpy()).all()
