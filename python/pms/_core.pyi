# Type stubs for the Rust extension module pms._core (filled in per family).
__version__: str
