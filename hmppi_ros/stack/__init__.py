"""Process-level helpers below ``tools/`` and ``experiments/``: start a three-node stack, lease a
DDS domain, observe a running stack.
"""
