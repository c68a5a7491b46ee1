"""The GRU predictor (MATH §4.2, Eqs. 32-36): ``nn.GRU`` + a linear head on the last step, sequence-to-one."""

from __future__ import annotations

import torch
from torch import nn


class GRUPredictor(nn.Module):
    """W past feature vectors -> the next target (MATLAB ``gruLayer(H, 'OutputMode', 'last')`` + FC).

    The head is linear, not the sigmoid of Eq. 36 (MATH §4.2 port notes).
    Shapes: ``(B, W, n_in) -> (B, n_out)``.
    """

    def __init__(
        self, n_in: int = 10, hidden: int = 128, layers: int = 1, n_out: int = 10,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        self.gru = nn.GRU(n_in, hidden, num_layers=layers, batch_first=True)
        self.head = nn.Linear(hidden, n_out)
        self.reset_parameters(generator)

    @torch.no_grad()
    def reset_parameters(self, generator: torch.Generator | None = None) -> None:
        """MATLAB's initialisers (MATH §6): Glorot input, orthogonal recurrent weights, zero biases."""
        for name, p in self.gru.named_parameters():
            if name.startswith("weight_ih"):
                nn.init.xavier_uniform_(p, generator=generator)
            elif name.startswith("weight_hh"):
                nn.init.orthogonal_(p, generator=generator)
            else:
                nn.init.zeros_(p)
        nn.init.xavier_uniform_(self.head.weight, generator=generator)
        nn.init.zeros_(self.head.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out, _ = self.gru(x)
        return self.head(out[:, -1])
