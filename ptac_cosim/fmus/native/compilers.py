"""The C compilers of the native build: the system ``cc`` and, with ``ziglang``, cross targets.

Every binary is compiled from the same sources with the same flags (``FLAGS``): C99, -O2, no
floating-point contraction (the laws' arithmetic stays Python's, term by term), hidden
visibility (only the FMI2_Export functions are exported), warnings on.

Platforms (FMI 2.0 names the folders ``linux64``, ``win64``, ``darwin64``):

* ``linux64``: with ziglang, the build against glibc 2.17 (``x86_64-linux-gnu.2.17``), which
  loads on any x86_64 Linux since 2012; without it, the system ``cc`` build (which needs the
  glibc it was linked against, e.g. ``exp@GLIBC_2.29``). The ``cc`` build is always made: it
  is the warning check and the fallback.
* ``win64``: ``x86_64-windows-gnu`` (a DLL that imports only KERNEL32.dll and the Universal C
  Runtime's ``api-ms-win-crt-*`` DLLs, part of Windows 10 and later).
* ``darwin64``: one universal ("fat") Mach-O dylib with an x86_64 and an arm64 slice
  (``x86_64-macos`` and ``aarch64-macos``, merged by :func:`universal_macho`, as ``lipo
  -create`` does): FMI 2.0 has only the one darwin folder, and macOS's loader picks the slice
  of the machine, Intel or Apple silicon.

FMI 3.0 names the folders by architecture and OS (:func:`fmi3_platform`): ``x86_64-linux``,
``x86_64-windows``, and one per architecture for macOS, ``x86_64-darwin`` and
``aarch64-darwin`` (no universal binary).
"""

from __future__ import annotations

import functools
import importlib.util
import platform as _platform
import shutil
import struct
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "FLAGS",
    "WARNINGS",
    "CompileError",
    "Compiler",
    "system_cc",
    "zig_available",
    "zig_targets",
    "universal_macho",
    "fmi3_platform",
]

#: The flags of every build (the compiler adds -shared, -fPIC where it applies, -o and the files).
FLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-fvisibility=hidden")
WARNINGS = ("-Wall", "-Wextra", "-pedantic")


class CompileError(RuntimeError):
    """A compiler failed; the message holds its command line and output."""


@dataclass(frozen=True)
class Compiler:
    """One way to build a shared library: a command prefix, a target, the binary's folder."""

    name: str  # "cc" | "zig:<target>"
    command: tuple[str, ...]
    platform: str  # the binaries/ folder it serves
    suffix: str  # .so | .dll | .dylib
    pic: bool = True

    def identity(self) -> str:
        """The compiler's version text (part of the build's content hash; asked once per process)."""
        return f"{self.name}: {_version(self.command)}"

    def compile(self, sources: list[Path], include: Path, out: Path, *, extra: tuple[str, ...] = ()) -> str:
        """Compile and link ``sources`` into the shared library ``out``; returns the compiler's
        diagnostics (warnings) text, "" when clean. Raises CompileError on failure."""
        cmd = [*self.command, *FLAGS, *WARNINGS, *extra, "-shared"]
        if self.pic:
            cmd.append("-fPIC")
        cmd += [f"-I{include}", "-o", str(out), *map(str, sources)]
        if self.suffix == ".so":
            cmd.append("-lm")
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False, cwd=out.parent)
        if proc.returncode != 0 or not out.is_file():
            raise CompileError(f"{' '.join(cmd)}\n{proc.stdout}{proc.stderr}")
        return (proc.stdout + proc.stderr).strip()


@functools.cache
def _version(command: tuple[str, ...]) -> str:
    """The first line ``command --version`` prints."""
    out = subprocess.run([*command, "--version"], capture_output=True, text=True, check=False)
    first = (out.stdout or out.stderr).strip().splitlines()
    return first[0] if first else "?"


def system_cc() -> Compiler:
    """The system C compiler (``cc``), for ``linux64``."""
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        raise CompileError("no system C compiler (cc, gcc or clang) on PATH")
    return Compiler("cc", (cc,), "linux64", ".so")


def zig_available() -> bool:
    """Whether the ``ziglang`` package is importable (``pip install 'ptac-cosim[native]'``)."""
    return importlib.util.find_spec("ziglang") is not None


def zig_targets() -> list[Compiler]:
    """The cross compilers of ziglang: linux64 (glibc 2.17), win64, darwin x86_64 and arm64."""
    zig = (sys.executable, "-m", "ziglang", "cc")
    return [
        Compiler("zig:x86_64-linux-gnu.2.17", (*zig, "-target", "x86_64-linux-gnu.2.17"), "linux64", ".so"),
        Compiler("zig:x86_64-windows-gnu", (*zig, "-target", "x86_64-windows-gnu"), "win64", ".dll", pic=False),
        Compiler("zig:x86_64-macos", (*zig, "-target", "x86_64-macos"), "darwin64", ".dylib"),
        Compiler("zig:aarch64-macos", (*zig, "-target", "aarch64-macos"), "darwin64", ".dylib"),
    ]


#: The FMI 3.0 folder of each cross target (the system cc's is the machine's, :func:`fmi3_platform`).
_FMI3_ZIG = {
    "zig:x86_64-linux-gnu.2.17": "x86_64-linux",
    "zig:x86_64-windows-gnu": "x86_64-windows",
    "zig:x86_64-macos": "x86_64-darwin",
    "zig:aarch64-macos": "aarch64-darwin",
}


def fmi3_platform(compiler: Compiler) -> str:
    """The FMI 3.0 ``binaries/`` folder (``<arch>-<os>``) of a compiler's binary.

    Raises
    ------
    CompileError
        For the system ``cc`` of a machine FMI 3.0 names no folder for here.
    """
    if compiler.name in _FMI3_ZIG:
        return _FMI3_ZIG[compiler.name]
    arch = {"x86_64": "x86_64", "amd64": "x86_64", "aarch64": "aarch64", "arm64": "aarch64"}.get(
        _platform.machine().lower()
    )
    if arch is None or compiler.platform != "linux64":
        raise CompileError(f"{compiler.name}: no FMI 3.0 platform folder for machine {_platform.machine()!r}")
    return f"{arch}-linux"


_FAT_MAGIC = 0xCAFEBABE
_MH_MAGIC_64 = 0xFEEDFACF


def universal_macho(slices: list[Path], out: Path) -> None:
    """Merge thin 64-bit Mach-O files into one universal binary (``lipo -create``).

    Each slice is placed at a 16 KiB-aligned offset (``align`` 14, what lipo uses for arm64
    and accepts for x86_64), after the big-endian fat header and its ``fat_arch`` entries.
    """
    header = struct.pack(">II", _FAT_MAGIC, len(slices))
    align = 14
    entries, blobs = [], []
    offset = 1 << align
    for path in slices:
        data = path.read_bytes()
        magic, cputype, cpusubtype = struct.unpack_from("<IiI", data)
        if magic != _MH_MAGIC_64:
            raise ValueError(f"{path}: not a thin 64-bit little-endian Mach-O file")
        entries.append(struct.pack(">iIIII", cputype, cpusubtype & 0x00FFFFFF, offset, len(data), align))
        blobs.append((offset, data))
        offset += (len(data) + (1 << align) - 1) // (1 << align) * (1 << align)
    image = bytearray(offset)
    head = header + b"".join(entries)
    image[: len(head)] = head
    for at, data in blobs:
        image[at : at + len(data)] = data
    out.write_bytes(bytes(image[: blobs[-1][0] + len(blobs[-1][1])]))
