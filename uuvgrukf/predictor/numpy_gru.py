"""The GRU predictor's forward pass in numpy, float64 (:class:`uuvgrukf.predictor.model.GRUPredictor` without
torch): what evaluate runs, so that a GRU estimator never imports torch (1.3-2.5 s and ~190 MB).

torch's ``nn.GRU`` equations, per layer and step, from h = 0, the gate rows stacked (r, z, n) in
``weight_ih_l{k}`` / ``weight_hh_l{k}`` as torch stores them::

    r = sigmoid(W_ir x + b_ir + W_hr h + b_hr)
    z = sigmoid(W_iz x + b_iz + W_hz h + b_hz)
    n = tanh(W_in x + b_in + r * (W_hn h + b_hn))
    h = (h - n) * z + n                            (= (1 - z) n + z h, in torch's order of operations)

then the linear head on the last layer's last step. As in torch's CPU kernel, each layer's input projection is one
matmul over every step; the recurrence is one matmul per step, over the whole batch.

The forward runs on one BLAS thread: its matrices are small ((B <= ~40, 128) x (128, 384) in a default evaluate), and
OpenBLAS threads a product above 2^18 multiply-adds, which on two shared cores made a call up to 8x slower (B = 16,
hidden 128, 10 steps: 12 ms on two threads, 1.4-1.5 ms on one; torch 1.9 ms on one thread, 3.3 ms on two). One
thread also makes the result independent of the thread count, so training's validation and evaluate compute the
same bits.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

_blas = None  # threadpoolctl's controller of the loaded BLAS, made on the first call (1-2 ms)


def _one_blas_thread():
    global _blas
    if _blas is None:
        from threadpoolctl import ThreadpoolController

        _blas = ThreadpoolController().select(user_api="blas")
    return _blas.limit(limits=1)


@dataclass(frozen=True)
class NumpyGRU:
    """``GRUPredictor``'s weights as float64 arrays per layer, called like it: ``(B, T, n_in) -> (B, n_out)``."""

    w_ih: tuple[np.ndarray, ...]  # (3H, n_in) for layer 0, (3H, H) above
    w_hh: tuple[np.ndarray, ...]  # (3H, H)
    b_ih: tuple[np.ndarray, ...]  # (3H,)
    b_hh: tuple[np.ndarray, ...]  # (3H,)
    head_w: np.ndarray  # (n_out, H)
    head_b: np.ndarray  # (n_out,)

    @classmethod
    def from_state_dict(cls, state: Mapping, n_in: int, hidden: int, layers: int, n_out: int) -> NumpyGRU:
        """From a ``GRUPredictor(n_in, hidden, layers, n_out)`` state dict (torch tensors or arrays, any float
        dtype). ValueError, naming the key, for a missing, extra or misshapen entry."""
        want = expected_shapes(n_in, hidden, layers, n_out)
        missing, extra = sorted(set(want) - set(state)), sorted(set(state) - set(want))
        if missing or extra:
            raise ValueError(f"state_dict: missing keys {missing}, unexpected keys {extra}")
        arrays = {}
        for key, shape in want.items():
            a = np.asarray(state[key], dtype=np.float64).copy()  # a copy: the model owns its weights
            if a.shape != shape:
                raise ValueError(f"state_dict[{key!r}] has shape {a.shape}, expected {shape}")
            arrays[key] = a
        per_layer = [tuple(arrays[f"gru.{name}_l{k}"] for k in range(layers))
                     for name in ("weight_ih", "weight_hh", "bias_ih", "bias_hh")]
        return cls(*per_layer, arrays["head.weight"], arrays["head.bias"])

    @classmethod
    def from_module(cls, model) -> NumpyGRU:
        """A float64 copy of a (trained) ``GRUPredictor``'s weights."""
        gru = model.gru
        return cls.from_state_dict(model.state_dict(), gru.input_size, gru.hidden_size, gru.num_layers,
                                   model.head.out_features)

    @property
    def hidden(self) -> int:
        return self.w_hh[0].shape[1]

    def state_dict(self) -> dict[str, np.ndarray]:
        """The weights under ``GRUPredictor``'s state-dict keys."""
        out = {}
        for name, arrays in zip(("weight_ih", "weight_hh", "bias_ih", "bias_hh"),
                                (self.w_ih, self.w_hh, self.b_ih, self.b_hh), strict=True):
            out |= {f"gru.{name}_l{k}": a for k, a in enumerate(arrays)}
        return out | {"head.weight": self.head_w, "head.bias": self.head_b}

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        b, steps = x.shape[:2]
        h_size = self.hidden
        seq = x
        # exp(-x) -> inf for x < -709: the sigmoid is then exactly 0, as torch's (and -> 0 for x > 745: 1)
        with _one_blas_thread(), np.errstate(over="ignore", under="ignore"):
            for k in range(len(self.w_ih)):
                gi = seq @ self.w_ih[k].T + self.b_ih[k]  # (B, T, 3H): every step's input projection at once
                w_hh, b_hh = self.w_hh[k].T, self.b_hh[k]
                h = np.zeros((b, h_size))
                outs = np.empty((b, steps, h_size)) if k + 1 < len(self.w_ih) else None
                for t in range(steps):
                    gh = h @ w_hh + b_hh
                    g = gi[:, t]
                    rz = 1.0 / (1.0 + np.exp(-(g[:, :2 * h_size] + gh[:, :2 * h_size])))
                    r, z = rz[:, :h_size], rz[:, h_size:]
                    n = np.tanh(g[:, 2 * h_size:] + r * gh[:, 2 * h_size:])
                    h = (h - n) * z + n
                    if outs is not None:
                        outs[:, t] = h
                seq = outs
        return h @ self.head_w.T + self.head_b


def expected_shapes(n_in: int, hidden: int, layers: int, n_out: int) -> dict[str, tuple[int, ...]]:
    """``GRUPredictor(n_in, hidden, layers, n_out)``'s state-dict keys and shapes."""
    out: dict[str, tuple[int, ...]] = {}
    for k in range(layers):
        out |= {f"gru.weight_ih_l{k}": (3 * hidden, n_in if k == 0 else hidden),
                f"gru.weight_hh_l{k}": (3 * hidden, hidden),
                f"gru.bias_ih_l{k}": (3 * hidden,), f"gru.bias_hh_l{k}": (3 * hidden,)}
    return out | {"head.weight": (n_out, hidden), "head.bias": (n_out,)}
