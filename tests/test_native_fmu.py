"""The native (C) FMUs as FMUs: model description, binaries, status codes, FMU state.

Built once per session for both shipped scenarios (``build_fmu(..., backend="native")``,
cross-compiled when ziglang is importable). The numerics themselves (parity with the Python
controller and plants) are tested in test_native_ctrl.py, test_native_plant.py and
test_native_host.py; here: what the FMI layer, the glue and the build add.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import json
import math
import platform
import shutil
import struct
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from ptac_cosim.config.scenario import load_scenario
from ptac_cosim.core.sampled import DEFAULT_H_MAX
from ptac_cosim.fmus.build import backend_dir, build_all, build_fmu
from ptac_cosim.fmus.fmi import FmuInstance
from ptac_cosim.fmus.native.binaries import read_macho, read_pe
from ptac_cosim.fmus.native.compilers import zig_available
from ptac_cosim.fmus.targets import scenario_targets

OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3
MODELS = ("WingRockController", "WingRock", "BenchmarkController", "Benchmark")
#: Every function of FMI 2.0 Co-Simulation (the common ones and the CS ones).
FMI2_CS = (
    "fmi2GetTypesPlatform fmi2GetVersion fmi2SetDebugLogging fmi2Instantiate fmi2FreeInstance "
    "fmi2SetupExperiment fmi2EnterInitializationMode fmi2ExitInitializationMode fmi2Terminate fmi2Reset "
    "fmi2GetReal fmi2GetInteger fmi2GetBoolean fmi2GetString fmi2SetReal fmi2SetInteger fmi2SetBoolean "
    "fmi2SetString fmi2GetFMUstate fmi2SetFMUstate fmi2FreeFMUstate fmi2SerializedFMUstateSize "
    "fmi2SerializeFMUstate fmi2DeSerializeFMUstate fmi2GetDirectionalDerivative fmi2SetRealInputDerivatives "
    "fmi2GetRealOutputDerivatives fmi2DoStep fmi2CancelStep fmi2GetStatus fmi2GetRealStatus "
    "fmi2GetIntegerStatus fmi2GetBooleanStatus fmi2GetStringStatus"
).split()


@pytest.fixture(scope="session")
def native_dir(tmp_path_factory) -> Path:
    """The native FMUs of both paper examples."""
    out = tmp_path_factory.mktemp("fmus")
    for name in ("wing-rock", "benchmark"):
        build_all(backend_dir(out, "native"), targets=scenario_targets(load_scenario(name)), progress=None,
                  backend="native")  # fmt: skip
    return backend_dir(out, "native")


@pytest.fixture
def open_native(native_dir):
    """Open native FMU instances by model name; all freed at the end of the test."""
    opened = []

    def make(model, name=None):
        inst = FmuInstance(native_dir / f"{model}.fmu", name or f"{model}_{len(opened)}")
        opened.append(inst)
        return inst

    yield make
    for inst in opened:
        inst.free()


def _record(native_dir, model) -> dict:
    return json.loads((native_dir / f"{model}.build.json").read_text())


def _messages(inst, since=0) -> list[tuple[int, str]]:
    return [(r.status, r.message) for r in inst.log[since:]]


def _fails(status, call, *args):
    with pytest.raises(FMICallException) as info:
        call(*args)
    assert info.value.status == status, info.value
    return info.value


# ---------------------------------------------------------------------------- description, binaries
@pytest.mark.parametrize("model", MODELS)
def test_native_fmu_validates(native_dir, fmu_dir, model):
    assert validate_fmu(str(native_dir / f"{model}.fmu")) == []
    assert validate_fmu(str(fmu_dir / f"{model}.fmu")) == []  # the pythonfmu FMU, table-driven, too


@pytest.mark.parametrize("model", MODELS)
def test_same_interface_as_the_pythonfmu_fmu(native_dir, fmu_dir, model):
    native = read_model_description(str(native_dir / f"{model}.fmu"))
    python = read_model_description(str(fmu_dir / f"{model}.fmu"))
    key = [(v.name, v.valueReference, v.causality, v.variability) for v in native.modelVariables]
    assert key == [(v.name, v.valueReference, v.causality, v.variability) for v in python.modelVariables]
    for n, p in zip(native.modelVariables, python.modelVariables, strict=True):
        assert (n.type, p.type) in {(p.type, p.type), ("Enumeration", "String")}, n.name
        if n.type == "Enumeration":  # the same default, by item name
            assert {i.value: i.name for i in n.declaredType.items}[str(n.start)] == p.start


def test_model_description_content(native_dir):
    md = read_model_description(str(native_dir / "WingRockController.fmu"))
    by_name = {v.name: v for v in md.modelVariables}
    assert [i.name for i in by_name["mode"].declaredType.items] == [
        "prescribed", "exponential", "super-exponential", "asymptotic",
    ]  # fmt: skip
    assert by_name["T"].unit == "s" and by_name["u"].initial == "calculated" and by_name["u"].start is None
    (u,) = [o for o in md.outputs if o.variable.name == "u"]
    assert sorted(d.name for d in u.dependencies) == ["x1", "x2"]
    assert {v.variable.name for v in md.initialUnknowns} == set(md_outputs(md))
    exp = md.defaultExperiment  # the controller's own: 2T, its h_max (core.sampled.DEFAULT_H_MAX)
    assert (float(exp.startTime), float(exp.stopTime), float(exp.stepSize)) == (0.0, 1.0, DEFAULT_H_MAX)
    assert float(by_name["h_max"].start) == DEFAULT_H_MAX == 0.02
    cs = md.coSimulation
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate and cs.canHandleVariableCommunicationStepSize
    assert not cs.needsExecutionTool
    assert {"ptac_fmi2.c", "ptac_law.c", "ptac_vars.c"} <= set(_source_files(md))
    plant = read_model_description(str(native_dir / "WingRock.fmu"))
    assert all(o.dependencies == [] for o in plant.outputs)  # the states do not depend directly on u
    assert {u.name for u in plant.unitDefinitions} >= {"rad", "rad/s", "1"}
    exp = plant.defaultExperiment  # the scenario's: its stop time, its co-simulation's h_max
    assert (float(exp.startTime), float(exp.stopTime), float(exp.stepSize)) == (0.0, 1.0, 0.01)


def _source_files(md) -> list[str]:
    """The SourceFiles of a model description (fmpy reads them as a build configuration)."""
    (config,) = md.buildConfigurations
    return [f for files in config.sourceFileSets for f in files.sourceFiles]


def md_outputs(md) -> list[str]:
    return [v.name for v in md.modelVariables if v.causality == "output"]


@pytest.mark.parametrize("model", MODELS)
def test_sources_are_complete(native_dir, model, tmp_path):
    """sources/ compiles on its own (the FMI headers included) into a library exporting fmi2*."""
    with zipfile.ZipFile(native_dir / f"{model}.fmu") as z:
        z.extractall(tmp_path)
    md = read_model_description(str(tmp_path / "modelDescription.xml"))
    src = tmp_path / "sources"
    out = tmp_path / "lib.so"
    flags = ["-std=c99", "-O1", "-Wall", "-Wextra", "-pedantic", "-Werror", "-fPIC", "-shared", "-fvisibility=hidden"]
    cmd = ["cc", *flags, f"-I{src}", "-o", str(out), *[str(src / f) for f in _source_files(md)], "-lm"]
    subprocess.run(cmd, check=True, capture_output=True)
    assert set(FMI2_CS) <= _elf_exports(out)
    for name in _source_files(md):  # no mutable globals: no object has a .data or .bss section of any size
        obj = tmp_path / f"{name}.o"
        subprocess.run(["cc", *flags[:-2], "-c", f"-I{src}", "-o", str(obj), str(src / name)], check=True)
        sizes = subprocess.run(["size", "-A", str(obj)], check=True, capture_output=True, text=True).stdout
        writable = [line for line in sizes.splitlines() if line.split()[:1] in ([".data"], [".bss"])]
        assert all(int(line.split()[1]) == 0 for line in writable), (name, writable)


def _elf_exports(path) -> set[str]:
    out = subprocess.run(["nm", "-D", "--defined-only", str(path)], check=True, capture_output=True, text=True)
    return {line.split()[-1] for line in out.stdout.splitlines() if " T " in line}


@pytest.mark.parametrize("model", MODELS)
def test_no_python_in_the_linux_binary(native_dir, model, tmp_path):
    with zipfile.ZipFile(native_dir / f"{model}.fmu") as z:
        z.extract(f"binaries/linux64/{model}.so", tmp_path)
    so = tmp_path / "binaries" / "linux64" / f"{model}.so"
    undefined = subprocess.run(["nm", "-D", "--undefined-only", str(so)], check=True, capture_output=True, text=True)
    names = [line.split()[-1] for line in undefined.stdout.splitlines()]
    assert names and not [n for n in names if n.startswith("Py") or n.startswith("_Py")]
    ldd = subprocess.run(["ldd", str(so)], check=True, capture_output=True, text=True).stdout
    assert "python" not in ldd.lower() and "libm" in ldd
    assert _elf_exports(so) == set(FMI2_CS)  # -fvisibility=hidden: nothing else is exported
    assert set(_record(native_dir, model)["warnings"].values()) == {""}  # every compiler: warning-free


needs_zig = pytest.mark.skipif(not zig_available(), reason="ziglang is not installed (pip install '.[native]')")


@needs_zig
@pytest.mark.parametrize("model", MODELS)
def test_cross_built_binaries_export_fmi2(native_dir, model, tmp_path):
    with zipfile.ZipFile(native_dir / f"{model}.fmu") as z:
        names = z.namelist()
        z.extractall(tmp_path)
    assert {
        f"binaries/{p}/{model}.{s}" for p, s in (("linux64", "so"), ("win64", "dll"), ("darwin64", "dylib"))
    } <= set(names)
    assert _record(native_dir, model)["binaries"] == {
        "linux64": ["zig:x86_64-linux-gnu.2.17"],
        "win64": ["zig:x86_64-windows-gnu"],
        "darwin64": ["zig:x86_64-macos", "zig:aarch64-macos"],
    }
    dll = read_pe(tmp_path / "binaries" / "win64" / f"{model}.dll")
    assert dll.arch == "x86_64" and set(FMI2_CS) <= dll.exports
    assert not [lib for lib in dll.libraries if "python" in lib.lower()]
    slices = read_macho(tmp_path / "binaries" / "darwin64" / f"{model}.dylib")
    assert sorted(s.arch for s in slices) == ["arm64", "x86_64"]  # one universal dylib
    for s in slices:
        assert set(FMI2_CS) <= s.exports, s.arch
        assert not [lib for lib in s.libraries if "python" in lib.lower()], s.arch
    so = tmp_path / "binaries" / "linux64" / f"{model}.so"
    versions = subprocess.run(["objdump", "-T", str(so)], check=True, capture_output=True, text=True).stdout
    glibc = {tuple(map(int, v.split("_")[1].rstrip(")").split("."))) for v in versions.split() if "GLIBC_" in v}
    assert max(glibc) <= (2, 17)  # the old-glibc baseline


@needs_zig
@pytest.mark.skipif(shutil.which("llvm-objdump") is None, reason="no llvm-objdump to cross-check the readers")
def test_export_readers_agree_with_llvm_objdump(native_dir, tmp_path):
    with zipfile.ZipFile(native_dir / "WingRock.fmu") as z:
        z.extractall(tmp_path)
    dll = tmp_path / "binaries" / "win64" / "WingRock.dll"
    text = subprocess.run(["llvm-objdump", "-p", str(dll)], check=True, capture_output=True, text=True).stdout
    table = text.split("Export Table:")[1].split("\n\n")[0]
    listed = {line.split()[-1] for line in table.splitlines() if line.strip()[:1].isdigit()}
    assert read_pe(dll).exports == listed and set(FMI2_CS) <= listed
    assert "KERNEL32.dll" in read_pe(dll).libraries
    dylib = tmp_path / "binaries" / "darwin64" / "WingRock.dylib"
    for s in read_macho(dylib):
        trie = subprocess.run(
            ["llvm-objdump", "--macho", "--exports-trie", f"--arch={s.arch}", str(dylib)],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
        listed = {line.split()[-1][1:] for line in trie.splitlines() if line.startswith("0x")}
        assert set(FMI2_CS) <= listed and {e for e in s.exports if e.startswith("fmi2")} == set(FMI2_CS), s.arch


def test_build_is_incremental_and_cc_only_without_zig(tmp_path):
    """Without the cross compilers the FMU carries the system cc's linux64 binary; a second
    build is skipped (content hash), a changed start value rebuilds, with a new GUID."""
    from ptac_cosim.fmus.native import build_native_fmu

    scn = load_scenario("wing-rock")
    plant = scenario_targets(scn)[1]
    first = build_native_fmu(plant, tmp_path, cross=False)
    assert first.built and json.loads((tmp_path / "WingRock.build.json").read_text())["binaries"] == {"linux64": ["cc"]}
    with zipfile.ZipFile(first.path) as z:
        assert [n for n in z.namelist() if n.startswith("binaries/")] == ["binaries/linux64/WingRock.so"]
    guid = read_model_description(str(first.path)).guid
    assert not build_native_fmu(plant, tmp_path, cross=False).built
    other = load_scenario("wing-rock", overrides=[("plant.x0", [0.3, 0.0])])
    again = build_fmu(scenario_targets(other)[1], tmp_path, backend="native")
    assert again.built and read_model_description(str(again.path)).guid != guid
    with FmuInstance(again.path, "p") as inst:
        inst.initialize(0.0, 1.0)
        assert inst.get_real(["x1"]) == [0.3]


# ---------------------------------------------------------------------------- status codes and messages
def _py_log_after(fmu_dir, model, action) -> list[str]:
    """The messages the pythonfmu FMU logs for the same action (for the same-text checks)."""
    inst = FmuInstance(fmu_dir / f"{model}.fmu", f"py_{model}")
    try:
        try:
            action(inst)
        except FMICallException:
            pass
        return [r.message for r in inst.log]
    finally:
        inst.free()


def test_invalid_parameter_is_an_error_and_refuses_every_step(open_native, fmu_dir):
    inst = open_native("WingRockController")
    inst.slave.setupExperiment(startTime=0.0)
    inst.set({"T": -1.0})
    inst.slave.enterInitializationMode()
    _fails(ERROR, inst.slave.exitInitializationMode)
    _fails(DISCARD, inst.do_step, 0.0, 0.01)
    assert inst.get_real(["u", "rho_hat"]) == [0.0, 1.0]  # a refused instance reads its start values
    native = [m for _, m in _messages(inst)]
    assert native[0].startswith("invalid parameter: T = -1.0") and native[1] == f"doStep refused: {native[0]}"

    def same(py):
        py.slave.setupExperiment(startTime=0.0)
        py.set({"T": -1.0})
        py.slave.enterInitializationMode()
        py.slave.exitInitializationMode()
        py.do_step(0.0, 0.01)

    assert native == _py_log_after(fmu_dir, "WingRockController", same)


@pytest.mark.parametrize("model", ["WingRockController", "Benchmark"])
def test_fixed_parameter_after_initialization(open_native, model):
    inst = open_native(model)
    inst.initialize(0.0, 1.0)
    name = "T" if "Controller" in model else "b0"
    before = inst.slave.getReal([inst.vr(name)])
    _fails(ERROR, inst.set, {name: 7.0})
    assert inst.slave.getReal([inst.vr(name)]) == before
    assert _messages(inst)[-1] == (
        ERROR,
        f"{name}: parameter (variability fixed) cannot be set after initialization (ignored)",
    )


@pytest.mark.parametrize("model", ["BenchmarkController", "WingRock"])
def test_unknown_value_reference_and_wrong_type(open_native, model):
    inst = open_native(model)
    _fails(ERROR, inst.slave.getReal, [9999])
    _fails(ERROR, inst.slave.setReal, [9999], [1.0])
    _fails(ERROR, inst.slave.getInteger, [inst.vr("x1")])
    _fails(ERROR, inst.slave.getString, [0])
    _fails(ERROR, inst.slave.setBoolean, [inst.vr("x1")], [True])
    first = inst.model_description.modelVariables[0].name
    assert [m for _, m in _messages(inst)] == [
        "getReal: valueReference 9999: no variable",
        "setReal: valueReference 9999: no variable (ignored)",
        "getInteger: valueReference {}: variable 'x1' is not a Integer".format(inst.vr("x1")),
        f"getString: valueReference 0: variable '{first}' is not a String",
        "setBoolean: valueReference {}: variable 'x1' is not a Boolean (ignored)".format(inst.vr("x1")),
    ]


def test_non_finite_controller_input(open_native, fmu_dir):
    def act(i):
        i.initialize(0.0, 1.0)
        i.set({"x1": math.nan, "x2": 0.0})
        assert i.get_real(["u"]) == [0.0]  # refused (logged), reads 0: a Warning, no exception
        i.do_step(0.0, 0.01)

    inst = open_native("WingRockController")
    assert _fails(DISCARD, act, inst).function == "fmi2DoStep"
    native = _messages(inst)
    assert native[0] == (ERROR, "getReal(u): x1 = nan: input must be finite (refused, reads 0)")
    assert native[-1][0] == ERROR and native[-1][1].startswith("doStep refused: ")
    assert [m for _, m in native] == _py_log_after(fmu_dir, "WingRockController", act)


@pytest.mark.parametrize("model,case", [("WingRock", "u"), ("WingRock", "switches"), ("Benchmark", "switches")])
def test_plant_discards(open_native, fmu_dir, model, case):
    inst = open_native(model)

    def act(i):
        i.initialize(0.0, 1.0)
        if case == "u":
            i.set({"u": math.inf})
            i.do_step(0.0, 0.01)
        else:
            i.do_step(0.0, 1e5)  # far more than 10000 switching instants of sgn(sin(omega t))

    with pytest.raises(FMICallException) as info:
        act(inst)
    assert info.value.status == DISCARD
    x = inst.get_real(inst.names("output"))
    assert x == [float(v) for v in _start_x(inst)]  # nothing changed
    native = [m for _, m in _messages(inst)]
    assert native[-1].startswith("doStep refused: ")
    assert native == _py_log_after(fmu_dir, model, act)


def _start_x(inst):
    return [v.start for v in inst.model_description.modelVariables if v.name.startswith("x0[")]


def test_wrong_state_calls_are_errors(open_native):
    inst = open_native("WingRockController")
    _fails(ERROR, inst.do_step, 0.0, 0.01)
    _fails(ERROR, inst.slave.exitInitializationMode)
    inst.initialize(0.0, 1.0)
    _fails(ERROR, inst.slave.setupExperiment, None, 0.0, None)
    _fails(ERROR, inst.slave.exitInitializationMode)
    _fails(ERROR, inst.do_step, 0.0, -0.01)
    inst.terminate()
    _fails(ERROR, inst.do_step, 0.0, 0.01)
    _fails(ERROR, inst.set, {"x1": 0.1})
    assert [m for _, m in _messages(inst)] == [
        "doStep before initialization (call exitInitializationMode first)",
        "exitInitializationMode: not allowed before initialization (ignored)",
        "setupExperiment: not allowed after initialization (ignored)",
        "exitInitializationMode: not allowed after initialization (ignored)",
        "doStep(t = 0.0, h = -0.01): t and h must be finite, h >= 0",
        "doStep: not allowed after terminate",
        "setReal(x1): not allowed after terminate (ignored)",
    ]
    inst.reset()  # back to instantiated
    inst.initialize(0.0, 1.0)
    inst.do_step(0.0, 0.01)


def test_unsupported_functions_are_errors(open_native):
    from ctypes import byref, c_double, c_int

    inst = open_native("WingRock")
    inst.initialize(0.0, 1.0)
    _fails(ERROR, inst.slave.setRealInputDerivatives, [inst.vr("u")], [1], [0.5])
    _fails(ERROR, inst.slave.getRealOutputDerivatives, [inst.vr("x1")], [1])
    _fails(ERROR, inst.slave.fmi2CancelStep, inst.slave.component)
    _fails(ERROR, inst.slave.fmi2GetStatus, inst.slave.component, 0, byref(c_int()))
    _fails(ERROR, inst.slave.setDebugLogging, True, ["logVerbose"])
    assert all(status == ERROR for status, _ in _messages(inst))
    assert "not supported" in _messages(inst)[0][1] and "unknown log category 'logVerbose'" in _messages(inst)[-1][1]
    inst.do_step(0.0, 0.25)
    t = c_double()
    inst.slave.fmi2GetRealStatus(inst.slave.component, 2, byref(t))  # fmi2LastSuccessfulTime
    assert t.value == 0.25


def test_enumeration_set_by_item_name(open_native):
    inst = open_native("WingRockController")
    inst.set({"mode": "super-exponential", "discretisation": "emulation"})
    assert inst.slave.getInteger([inst.vr("mode"), inst.vr("discretisation")]) == [2, 1]
    with pytest.raises(ValueError, match=r"\.mode = 'fast': not an item of Mode \(prescribed = 0, exponential = 1"):
        inst.set({"mode": "fast"})
    _fails(ERROR, inst.slave.setInteger, [inst.vr("mode")], [7])
    assert _messages(inst)[-1][1] == "setInteger(mode = 7): not an item of its Enumeration (0 .. 3) (ignored)"


def test_stop_time_never_overrides_T(open_native):
    """A stopTime before T changes nothing: the law still runs to T (mu is the same)."""
    mus = []
    for stop in (0.3, 2.0):
        inst = open_native("WingRockController")
        inst.initialize(0.0, stop)
        inst.set({"x1": 0.2, "x2": 0.0})
        for k in range(40):
            inst.do_step(k * 0.01, 0.01)
        mus.append(inst.get_real(["mu", "u"]))
    assert mus[0] == mus[1] and mus[0][0] > 0


# ---------------------------------------------------------------------------- FMU state
def _loop_steps(ctrl, plant, t, h, count):
    outs = []
    for _ in range(count):
        x = plant.get_real(plant.names("output"))
        ctrl.set(dict(zip(ctrl.names("input"), x, strict=True)))
        u = ctrl.get_real(ctrl.names("output"))
        plant.set({"u": u[0]})
        ctrl.do_step(t, h)
        plant.do_step(t, h)
        t += h
        outs.append((x, u))
    return outs


@pytest.mark.parametrize("scenario", ["WingRock", "Benchmark"])
@pytest.mark.parametrize("serialize", [False, True])
def test_state_round_trip_is_bit_identical(open_native, scenario, serialize):
    ctrl, plant = open_native(f"{scenario}Controller"), open_native(scenario)
    ctrl.initialize(0.0, 3.0)
    plant.initialize(0.0, 3.0)
    _loop_steps(ctrl, plant, 0.0, 0.01, 5)
    saved = [i.slave.getFMUstate() for i in (ctrl, plant)]
    blobs = [i.slave.serializeFMUstate(s) for i, s in zip((ctrl, plant), saved, strict=True)]
    first = _loop_steps(ctrl, plant, 0.05, 0.01, 5)
    for inst, state, blob in zip((ctrl, plant), saved, blobs, strict=True):
        if serialize:
            state = inst.slave.deSerializeFMUstate(blob)
            assert inst.slave.serializeFMUstate(state) == blob  # bytes -> state -> bytes: identical
        inst.slave.setFMUstate(state)
    again = _loop_steps(ctrl, plant, 0.05, 0.01, 5)
    assert again == first  # bit-identical (==, not approx)


@pytest.mark.parametrize("model", ["WingRockController", "WingRock"])
def test_garbled_or_foreign_state_is_refused(open_native, model):
    inst, other = open_native(model), open_native("Benchmark" if "Controller" in model else "BenchmarkController")
    inst.initialize(0.0, 1.0)
    other.initialize(0.0, 1.0)
    blob = inst.slave.serializeFMUstate(inst.slave.getFMUstate())
    before = inst.get_real(inst.names("output"))
    foreign = other.slave.serializeFMUstate(other.slave.getFMUstate())
    flipped = bytearray(blob)
    flipped[len(blob) // 2] ^= 0x40
    for bad, why in (
        (bytes(flipped), "checksum mismatch"),
        (blob[:-8], "size"),
        (foreign, "size" if len(foreign) != len(blob) else "another FMU"),
        (b"\0" * len(blob), "no ptac-cosim FMU state"),
        (_resealed(blob, 96, struct.pack("<i", 7)), "an invalid lifecycle state"),
        (blob[:24] + b"\xff\n{gu\x01" + blob[30:], "the state of another FMU (GUID ??{gu?"),  # GUID at 24
    ):
        _fails(ERROR, inst.slave.deSerializeFMUstate, bad)
        assert why in _messages(inst)[-1][1] and "not a state of this FMU" in _messages(inst)[-1][1]
        assert _messages(inst)[-1][1].isprintable()  # a garbled GUID's bytes never reach the log
    assert inst.get_real(inst.names("output")) == before  # nothing changed
    inst.do_step(0.0, 0.01)  # and the instance runs on


def _resealed(blob: bytes, at: int, data: bytes) -> bytes:
    """``blob`` with ``data`` written at ``at`` and its FNV-1a checksum (header offset 88, over
    the bytes from 96 on: ptac_fmi2.c's PtacStateHeader) made to match again."""
    out = bytearray(blob)
    out[at : at + len(data)] = data
    h = 14695981039346656037
    for byte in out[96:]:
        h = ((h ^ byte) * 1099511628211) % 2**64
    out[88:96] = struct.pack("<Q", h)
    return bytes(out)


def test_instances_are_independent(open_native):
    """Two controllers with different T, stepped interleaved, give what each gives alone."""

    def run(insts):
        for inst, T in insts:
            inst.initialize(0.0, 2.0, {"T": T})
        outs = {T: [] for _, T in insts}
        for k in range(30):
            for inst, T in insts:
                inst.set({"x1": 0.2 * (1 - k / 40), "x2": -0.1})
                outs[T].append(inst.get_real(["u", "mu", "rho_hat"]))
                inst.do_step(k * 0.01, 0.01)
        return outs

    together = run([(open_native("WingRockController"), 0.5), (open_native("WingRockController"), 0.8)])
    alone = {**run([(open_native("WingRockController"), 0.5)]), **run([(open_native("WingRockController"), 0.8)])}
    assert together == alone and together[0.5] != together[0.8]


def _fixed_step_log(fmus: Path, scenario: str, start: dict, h: float, steps: int) -> tuple[list, list]:
    """A closed loop at a fixed step until the end or a refusal: (every logged (status, message)
    of both FMUs and the refusal's call and status, the outputs at each step)."""
    ctrl, plant = FmuInstance(fmus / f"{scenario}Controller.fmu", "c"), FmuInstance(fmus / f"{scenario}.fmu", "p")
    outs, refusal = [], None
    try:
        ctrl.initialize(0.0, 3.0, start)  # a Warning (ConditionWarning) does not raise
        plant.initialize(0.0, 3.0)
        for k in range(steps):
            try:
                outs += _loop_steps(ctrl, plant, k * h, h, 1)
            except FMICallException as exc:
                refusal = (exc.function, exc.status)
                break
        return [(r.status, r.message) for r in ctrl.log + plant.log] + [refusal], outs
    finally:
        ctrl.free()
        plant.free()


@pytest.mark.parametrize(
    "scenario,start,h,steps",
    [
        ("WingRock", {"check_conditions": False, "k[1]": 1.5}, 0.01, 5),  # ConditionWarning at initialization
        ("WingRock", {}, 0.05, 12),  # the fixed-step guard ends the phase before T = 0.5
        ("Benchmark", {"discretisation": "emulation"}, 0.1, 25),  # the emulated law at a coarse step: a refusal
        ("Benchmark", {"mode": "exponential", "eps0": 1.0, "eps_decay": 1.7e308}, 0.01, 3),  # reads overflow
    ],
)
def test_same_log_and_outputs_as_the_pythonfmu_fmus(native_dir, fmu_dir, scenario, start, h, steps):
    native, native_out = _fixed_step_log(native_dir, scenario, start, h, steps)
    python, python_out = _fixed_step_log(fmu_dir, scenario, start, h, steps)
    # scipy's own warnings (dop853: step size becomes too small) exist only in the Python plant
    python = [r for r in python if r is None or "UserWarning: dop853" not in str(r[1])]
    assert native == python and len(native) > 1  # the same messages, statuses and refusal
    for (xn, un), (xp, up) in zip(native_out, python_out, strict=True):
        assert xn == pytest.approx(xp, rel=1e-9, abs=1e-12) and un == pytest.approx(up, rel=1e-9, abs=1e-12)


_LIBM = ctypes.CDLL(ctypes.util.find_library("m")) if ctypes.util.find_library("m") else None
_FE = {"invalid": 0x01, "divbyzero": 0x04, "overflow": 0x08}  # <fenv.h> on x86-64 Linux


@pytest.mark.skipif(_LIBM is None or platform.machine() != "x86_64", reason="x86-64 <fenv.h> values")
@pytest.mark.parametrize("host_flags", [0, _FE["overflow"], _FE["invalid"] | _FE["divbyzero"]])
@pytest.mark.parametrize("x", [[0.2, 0.0, -0.2], [1e60, 1e60, -1e60]], ids=["nominal", "overflowing"])
def test_host_fe_flags_are_left_as_they_were(open_native, host_flags, x):
    """The controller's arithmetic (its law overflowing, a NaN compared) never changes the host's
    floating-point exception flags: each fmi2 call that computes puts them back."""
    inst = open_native("BenchmarkController")
    inst.initialize(0.0, 1.0)
    outputs = inst.names("output")
    slave = inst.slave
    mask = sum(_FE.values())
    _LIBM.feclearexcept(mask)
    _LIBM.feraiseexcept(host_flags)
    slave.setReal([inst.vr(f"x{i + 1}") for i in range(3)], x)
    slave.getReal([inst.vr(n) for n in outputs])  # the step-aware law: chain predictions, the law
    try:
        slave.doStep(0.0, 1e-3)  # the elapsed step's estimators (an overflowing state may be refused)
    except FMICallException:
        pass
    slave.getReal([inst.vr(n) for n in outputs])
    after = _LIBM.fetestexcept(mask)
    _LIBM.feclearexcept(mask)
    assert after == host_flags


# ---------------------------------------------------------------------------- glue against pythonfmu
def _both(native_dir: Path, fmu_dir: Path, model: str, action) -> list:
    """``action(inst)`` on the native FMU and on the pythonfmu FMU of ``model``: (native, python)."""
    results = []
    for folder, name in ((native_dir, f"nat_{model}"), (fmu_dir, f"py_{model}")):
        inst = FmuInstance(folder / f"{model}.fmu", name)
        try:
            results.append(action(inst))
        finally:
            inst.free()
    return results


@pytest.mark.parametrize("model", ["WingRockController", "BenchmarkController"])
def test_controller_inputs_read_back_as_set(native_dir, fmu_dir, model):
    """ptac_ctrl_fmu.c's ptac_model_get_input: getReal of an input (x1, x2, ...) reads what was set,
    before initialization, after it and around a step, on both FMUs alike."""
    n = 2 if model.startswith("WingRock") else 3
    names = [f"x{i + 1}" for i in range(n)]
    sets = [[0.3, -0.1, 0.05][:n], [0.25, 0.2, -0.4][:n], [-1.5e-3, 7.0, 1e-300][:n]]

    def act(inst):
        reads = [inst.get_real(names)]  # the start values
        inst.set(dict(zip(names, sets[0], strict=True)))
        reads.append(inst.get_real(names))  # before initialization
        inst.initialize(0.0, 1.0)
        reads.append(inst.get_real(names))  # carried into the controller at exitInitializationMode
        inst.set(dict(zip(names, sets[1], strict=True)))
        reads.append(inst.get_real(names))
        inst.do_step(0.0, 0.01)
        reads.append(inst.get_real(names))  # a step does not change an input
        inst.set(dict(zip(names, sets[2], strict=True)))
        reads.append(inst.get_real(names))
        return reads, [(r.status, r.message) for r in inst.log]

    (native, native_log), (python, python_log) = _both(native_dir, fmu_dir, model, act)
    assert native == python
    assert native[0] == [0.0] * n
    assert native[1:] == [sets[0], sets[0], sets[1], sets[1], sets[2]]
    assert native_log == python_log == []


def _status(call, *args) -> int:
    """The FMI status of a call: OK, or that of the FMICallException it raised."""
    try:
        call(*args)
    except FMICallException as exc:
        return exc.status
    return OK


@pytest.mark.parametrize(
    "model,name,value,words",
    [
        ("WingRock", "x0[1]", math.nan, ["invalid parameter: x0[1] = nan", "must be finite"]),
        ("WingRock", "b0", math.inf, ["invalid parameter: b0 = inf", "must be finite"]),
        ("Benchmark", "w_sgn", -math.inf, ["invalid parameter: w_sgn = -inf", "must be finite"]),
    ],
)
def test_plant_refuses_invalid_data_at_exit_initialization(native_dir, fmu_dir, model, name, value, words):
    """ptac_plant_fmu.c's ptac_model_exit_init on invalid data: both plant FMUs refuse at
    exitInitializationMode with the same logged Error, then Discard every step and read x0.

    The one difference is the status of exitInitializationMode itself, as README.md's table and
    docs/native.md document: fmi2Error on the native FMU, fmi2OK (the Error only logged) on the
    pythonfmu one, which has no way to return fmi2Error from it.
    """

    def act(inst):
        inst.setup_experiment(0.0, 1.0)
        inst.set({name: value})
        inst.enter_initialization_mode()
        exit_status = _status(inst.exit_initialization_mode)
        step_status = _status(inst.do_step, 0.0, 0.01)
        x = inst.get_real(inst.names("output"))
        return exit_status, step_status, x, [(r.status, r.message) for r in inst.log]

    native, python = _both(native_dir, fmu_dir, model, act)
    assert (native[0], python[0]) == (ERROR, OK)  # the documented difference
    assert native[1] == python[1] == DISCARD
    assert native[3] == python[3]  # the same statuses and messages logged
    (status, message), (step_log_status, step_message), *reads_log = native[3]
    assert status == step_log_status == ERROR
    assert all(w in message for w in words), message
    assert step_message == f"doStep refused: {message}"
    starts = {v.name: float(v.start) for v in read_model_description(str(native_dir / f"{model}.fmu")).modelVariables
              if v.name.startswith("x0[")}  # fmt: skip
    x0 = [value if f"x0[{i + 1}]" == name else starts[f"x0[{i + 1}]"] for i in range(len(native[2]))]
    # a refused plant reads its x0; a non-finite one reads 0, logged as refused
    assert native[2] == python[2] == [v if math.isfinite(v) else 0.0 for v in x0]
    assert reads_log == [
        (ERROR, f"getReal(x{i + 1}) = {v!r}: non-finite value refused (reads 0)") for i, v in enumerate(x0)
        if not math.isfinite(v)
    ]  # fmt: skip


@pytest.fixture(scope="module")
def eq_plant_fmus(fmu_dir) -> dict[str, Path]:
    """The wing-rock plant from equations (docs/examples) as an FMU of each target, built where
    the co-simulation builds it (so test_equations_plant.py reuses them in one session)."""
    from ptac_cosim.config.experiment import experiment
    from ptac_cosim.fmus.targets import fmu_targets

    exp = experiment(Path(__file__).resolve().parents[1] / "docs" / "examples" / "wing-rock-equations.toml")
    _, plant = fmu_targets(exp.scenario, exp.fmu_base)
    return {t: build_fmu(plant, backend_dir(fmu_dir, t), backend=t).path for t in ("pythonfmu", "native")}


def _eq_steps(inst, t, h, count) -> list[list[float]]:
    outs = []
    for _ in range(count):
        inst.set({"u": 0.4 * math.cos(5.0 * t)})
        inst.do_step(t, h)
        t += h
        outs.append(inst.get_real(inst.names("output")))
    return outs


def test_equation_plant_state_round_trip(eq_plant_fmus):
    """ptac_eqplant_fmu.c's ptac_model_check_state: a plant from equations saved after 4 steps,
    stepped on over a switching instant (pi/3), restored (from the handle, then from the
    serialized bytes) and stepped again gives the first run's outputs exactly on each target, and
    the two targets agree to 1e-9 relative."""
    runs = {}
    for target, path in eq_plant_fmus.items():
        inst = FmuInstance(path, f"eq_{target}")
        try:
            inst.initialize(0.0, 2.0)
            _eq_steps(inst, 0.0, 0.1, 4)
            state = inst.get_state()
            blob = inst.slave.serializeFMUstate(state)
            first = _eq_steps(inst, 0.4, 0.1, 8)  # to 1.2: over sgn(sin(3 t))'s switch at pi/3
            inst.set_state(state)
            again = _eq_steps(inst, 0.4, 0.1, 8)
            inst.set_state(inst.slave.deSerializeFMUstate(blob))
            from_bytes = _eq_steps(inst, 0.4, 0.1, 8)
            inst.free_state(state)
            assert again == first and from_bytes == first, target  # bit-identical on one target
            assert [(r.status, r.message) for r in inst.log] == [], target
            runs[target] = first
        finally:
            inst.free()
    for xn, xp in zip(runs["native"], runs["pythonfmu"], strict=True):
        assert xn == pytest.approx(xp, rel=1e-9, abs=1e-12)
    assert runs["native"][-1] != runs["native"][0]  # the state moved
