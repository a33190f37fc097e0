"""Network building blocks shared by the field encoder (``field.encoder``) and the policies
(``rl.modules``): a leaf module (torch only), so neither layer imports the other for them."""

from __future__ import annotations

from torch import nn


def mlp(inp: int, hidden, out: int, act=nn.ELU) -> nn.Sequential:
    layers, d = [], inp
    for h in hidden:
        layers += [nn.Linear(d, h), act()]
        d = h
    layers.append(nn.Linear(d, out))
    return nn.Sequential(*layers)
