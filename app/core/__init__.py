"""Control core: input, processing, control (safety), link, sim, logs and motion output, wired
together by `engine.CockpitCore`. Never imports Qt. docs/architecture.md shows the layers and
what may import what (enforced by tests/test_layers.py).
"""
