"""Warp kernels of fold_warp, one module per concern, each with a thin Python launcher.

Installed as ``fold_warp.kernels`` (see pyproject's package-dir mapping).
"""
