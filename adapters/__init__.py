"""Adapters from hdtfusion's core to devices and file formats.

Each adapter is a sub-package installed with hdtfusion and importable as
``hdtfusion.adapters.<name>``; its optional dependencies come with an extra
(``pip install "hdtfusion[mcap]"``) and are imported only when the adapter needs them.
"""
