"""UOTCS Lab in the browser: viser GUI, per-tab sessions and the real-time session loop.

Nothing here computes physics or control: ``uotcs_core`` does. ``session`` holds one
tab's inputs and state, ``loop`` steps every session as one batch, ``panels`` builds the
controls and plots, ``main`` is the ``uotcs-lab`` entry point.
"""
