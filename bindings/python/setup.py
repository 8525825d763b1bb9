"""Builds librtanim from the repository's Cargo.toml (../../) into the wheel, as the file
rtanim/_librtanim.<suffix>.so that rtanim/_lib.py loads first. Only the library is built
(`cargo rustc --lib`, which setuptools-rust runs, with --no-default-features: the `cli`
feature is the command-line program's). Needs cargo and a C linker; the wheel's tag is
py3-none-<platform> because the library does not use the Python C API.

Build from this directory in place (`pip install ./bindings/python`, `pip wheel
./bindings/python`): the sources outside bindings/python are not part of an sdist.
CARGO_TARGET_DIR is honoured (default: the repository's target/, shared with `cargo build`).
"""

from setuptools import setup
from setuptools_rust import Binding, RustExtension, Strip

try:
    from setuptools.command.bdist_wheel import bdist_wheel
except ImportError:  # setuptools < 70.1 (pyproject.toml asks for newer; for direct setup.py use)
    from wheel.bdist_wheel import bdist_wheel  # type: ignore[no-redef]


class PlatformOnlyWheel(bdist_wheel):
    """Tags the wheel py3-none-<platform>: the bundled library is plain C, loaded with ctypes,
    so any Python 3 of the platform can use it (setuptools-rust extends this class)."""

    def get_tag(self):
        _, _, plat = super().get_tag()
        return "py3", "none", plat


setup(
    rust_extensions=[
        RustExtension(
            "rtanim._librtanim",
            path="../../Cargo.toml",
            binding=Binding.NoBinding,
            args=["--no-default-features"],
            strip=Strip.Debug,  # the release profile keeps line tables for profiling
        )
    ],
    cmdclass={"bdist_wheel": PlatformOnlyWheel},
    zip_safe=False,
)
