"""What a cross-built FMU binary exports and links against, read from its own tables.

Small readers of the two foreign formats the native build produces (no tool needed):

* PE/COFF (win64 DLL): the export directory's names and the import directory's DLL names;
* Mach-O (darwin64 dylib, thin or universal): per slice, its architecture, the external
  defined symbols of LC_SYMTAB (without the leading underscore) and the LC_LOAD_DYLIB names.

For ELF (linux64) use ``nm -D`` and ``ldd``.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

__all__ = ["BinaryInfo", "read_pe", "read_macho"]


@dataclass(frozen=True)
class BinaryInfo:
    """One binary (or one slice of a universal Mach-O file)."""

    arch: str
    exports: frozenset[str]
    libraries: tuple[str, ...]


def _cstr(data: bytes, at: int) -> str:
    end = data.index(b"\0", at)
    return data[at:end].decode("ascii", "replace")


def read_pe(path: str | Path) -> BinaryInfo:
    """The exports and imported DLLs of a PE32+ (x86_64) DLL."""
    data = Path(path).read_bytes()
    if data[:2] != b"MZ":
        raise ValueError(f"{path}: not a PE file")
    pe = struct.unpack_from("<I", data, 0x3C)[0]
    if data[pe : pe + 4] != b"PE\0\0":
        raise ValueError(f"{path}: no PE signature")
    machine, nsections, _, _, _, opt_size, _ = struct.unpack_from("<HHIIIHH", data, pe + 4)
    opt = pe + 24
    if struct.unpack_from("<H", data, opt)[0] != 0x20B:
        raise ValueError(f"{path}: not PE32+")
    dirs = opt + 112
    export_rva, _ = struct.unpack_from("<II", data, dirs)
    import_rva, _ = struct.unpack_from("<II", data, dirs + 8)
    sections = []
    for i in range(nsections):
        vsize, vaddr, rawsize, rawptr = struct.unpack_from("<IIII", data, opt + opt_size + 40 * i + 8)
        sections.append((vaddr, max(vsize, rawsize), rawptr))

    def at(rva: int) -> int:
        for vaddr, size, rawptr in sections:
            if vaddr <= rva < vaddr + size:
                return rva - vaddr + rawptr
        raise ValueError(f"{path}: RVA {rva:#x} in no section")

    exports: set[str] = set()
    if export_rva:
        d = at(export_rva)
        nnames = struct.unpack_from("<I", data, d + 24)[0]
        names_rva = struct.unpack_from("<I", data, d + 32)[0]
        for i in range(nnames):
            exports.add(_cstr(data, at(struct.unpack_from("<I", data, at(names_rva) + 4 * i)[0])))
    libraries = []
    if import_rva:
        d = at(import_rva)
        while True:
            desc = struct.unpack_from("<IIIII", data, d)
            if not any(desc):
                break
            libraries.append(_cstr(data, at(desc[3])))
            d += 20
    arch = {0x8664: "x86_64", 0xAA64: "arm64"}.get(machine, hex(machine))
    return BinaryInfo(arch, frozenset(exports), tuple(libraries))


_CPU = {0x01000007: "x86_64", 0x0100000C: "arm64"}
_LC_SYMTAB, _LC_LOAD_DYLIB = 0x2, 0xC
_N_EXT, _N_TYPE, _N_SECT = 0x01, 0x0E, 0x0E


def _macho_slice(data: bytes, base: int) -> BinaryInfo:
    magic, cputype, _, _, ncmds, _, _, _ = struct.unpack_from("<IiIIIIII", data, base)
    if magic != 0xFEEDFACF:
        raise ValueError("not a 64-bit little-endian Mach-O slice")
    exports: set[str] = set()
    libraries = []
    cmd_at = base + 32
    for _ in range(ncmds):
        cmd, size = struct.unpack_from("<II", data, cmd_at)
        if cmd == _LC_SYMTAB:
            symoff, nsyms, stroff, _ = struct.unpack_from("<IIII", data, cmd_at + 8)
            for i in range(nsyms):
                strx, ntype, _, _, _ = struct.unpack_from("<IBBHQ", data, base + symoff + 16 * i)
                if ntype & _N_EXT and ntype & _N_TYPE == _N_SECT:
                    name = _cstr(data, base + stroff + strx)
                    exports.add(name[1:] if name.startswith("_") else name)
        elif cmd == _LC_LOAD_DYLIB:
            name_off = struct.unpack_from("<I", data, cmd_at + 8)[0]
            libraries.append(_cstr(data, cmd_at + name_off))
        cmd_at += size
    return BinaryInfo(_CPU.get(cputype, hex(cputype)), frozenset(exports), tuple(libraries))


def read_macho(path: str | Path) -> list[BinaryInfo]:
    """Each slice of a Mach-O file (one for a thin file, one per architecture for a universal one)."""
    data = Path(path).read_bytes()
    if struct.unpack_from(">I", data)[0] == 0xCAFEBABE:
        count = struct.unpack_from(">I", data, 4)[0]
        return [_macho_slice(data, struct.unpack_from(">iIIII", data, 8 + 20 * i)[2]) for i in range(count)]
    return [_macho_slice(data, 0)]
