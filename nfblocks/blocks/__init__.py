"""The block contract (:class:`Block`) and every bundled block."""
