"""The C ↔ Python mirror as a checked contract (ptac_cosim/fmus/native/manifest.py, mirror.py).

The real tree must check clean; planted renames in temporary copies (a C function, a Python
twin, a test, a stale comment) must each be reported as exactly the row they break. The shared
header's copy beside the C sources must be what cshared prints from the Python constants.
"""

from __future__ import annotations

import functools
import shutil
import types
from pathlib import Path

import pytest

from ptac_cosim.fmus.native import cshared, manifest
from ptac_cosim.fmus.native.builder import C_DIR
from ptac_cosim.fmus.native.manifest import MIRROR, MIRRORED_FILES, Twin
from ptac_cosim.fmus.native.mirror import c_functions, check_mirror, resolve_twin

ROOT = Path(__file__).resolve().parents[1]
#: The checker with the tests' paths taken from this checkout (the package may be installed elsewhere).
check = functools.partial(check_mirror, tests_root=ROOT)


@pytest.fixture
def c_copy(tmp_path: Path) -> Path:
    folder = tmp_path / "c"
    shutil.copytree(C_DIR, folder)
    return folder


def test_the_mirror_holds_on_the_real_tree() -> None:
    problems = check(C_DIR)
    assert problems == [], "\n".join(problems)


def test_every_c_function_of_the_mirrored_files_has_one_row() -> None:
    rows = {(r.file, r.c) for r in MIRROR}
    defined = {(f, name) for f in MIRRORED_FILES for name, _ in c_functions((C_DIR / f).read_text())}
    assert rows == defined
    assert len(MIRROR) == len(rows) > 120


def test_the_parser_reads_definitions_not_prototypes_calls_or_macros() -> None:
    text = """
    #define PTAC_F(x) static int macro_fn(int x) { return x; }
    static int proto(int a);
    /* static int in_comment(void) { } */
    static const char *s = "static int in_string(void) {";
    typedef struct { int a; } S;
    static const double table[2] = {1.0, 2.0};
    static int
    multi_line(const double *x,
               int (*cb)(int))
    {
        if (x) { return cb(1); }
        return 0;
    }
    #if A
    static int twice(void) { return 1; }
    #else
    static int twice(void) { return 2; }
    #endif
    """
    assert [name for name, _ in c_functions(text)] == ["multi_line", "twice"]


def _planted(c_copy: Path, file: str, old: str, new: str) -> None:
    path = c_copy / file
    text = path.read_text()
    assert text.count(f" {old}(") >= 1
    path.write_text(text.replace(f" {old}(", f" {new}("))


def test_a_renamed_c_function_is_reported_as_its_row_and_as_unlisted(c_copy: Path) -> None:
    _planted(c_copy, "ptac_ctrl.c", "tau_schedule_limit", "tau_schedule_cap")
    assert check(c_copy) == [
        "row ptac_ctrl.c:tau_schedule_limit: tau_schedule_limit is not defined in ptac_ctrl.c (renamed or removed?)",
        "ptac_ctrl.c:tau_schedule_cap: a C function with no row in the manifest",
    ]


def test_a_removed_plant_function_is_reported(c_copy: Path) -> None:
    _planted(c_copy, "ptac_plant.c", "switch_range", "switch_range_renamed")
    problems = check(c_copy)
    assert problems == [
        "row ptac_plant.c:switch_range: switch_range is not defined in ptac_plant.c (renamed or removed?)",
        "ptac_plant.c:switch_range_renamed: a C function with no row in the manifest",
    ]


def test_a_renamed_glue_function_is_reported_as_that_files_row_only(c_copy: Path) -> None:
    """The three glue files define the same ptac_model_* names: a rename in one is that file's row."""
    _planted(c_copy, "ptac_plant_fmu.c", "ptac_model_step", "ptac_model_advance")
    assert check(c_copy) == [
        "row ptac_plant_fmu.c:ptac_model_step: ptac_model_step is not defined in ptac_plant_fmu.c"
        " (renamed or removed?)",
        "ptac_plant_fmu.c:ptac_model_advance: a C function with no row in the manifest",
    ]


def test_every_glue_function_has_a_row_per_file() -> None:
    glue = ("ptac_ctrl_fmu.c", "ptac_plant_fmu.c", "ptac_eqplant_fmu.c")
    assert set(glue) <= set(MIRRORED_FILES)
    shared = [{r.c for r in MIRROR if r.file == f and r.c.startswith("ptac_model_")} for f in glue]
    assert shared[0] == shared[1] == shared[2] and len(shared[0]) == 10  # ptac_model.h's ten
    assert len([r for r in MIRROR if r.file == "ptac_ctrl_fmu.c"]) == 15


_ADAPTER = "ptac_cosim.fmus._fmu_src.ptac_controller"


def test_a_removed_adapter_method_is_reported_as_its_row(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """The controller adapter's on_exit_init renamed in a copy of its source: exactly the glue row
    ptac_ctrl_fmu.c:ptac_model_exit_init breaks (the plants' rows name PtacPlant.on_exit_init)."""
    import importlib.util

    real = importlib.util.find_spec(_ADAPTER)
    text = Path(real.origin).read_text()
    assert text.count("    def on_exit_init(self):") == 1
    copy = tmp_path / "ptac_controller.py"
    copy.write_text(text.replace("    def on_exit_init(self):", "    def on_exit_initialization(self):"))
    find_spec = importlib.util.find_spec

    def patched(name: str, *args: object) -> object:
        spec = find_spec(name, *args)
        return importlib.util.spec_from_file_location(name, copy) if name == _ADAPTER else spec

    monkeypatch.setattr(importlib.util, "find_spec", patched)
    (problem,) = check(C_DIR)
    assert problem.startswith(
        f"row ptac_ctrl_fmu.c:ptac_model_exit_init: the Python twin 'source: {_ADAPTER}.PtacController.on_exit_init'"
        f" does not resolve: {_ADAPTER} ("
    )
    assert problem.endswith("defines no 'on_exit_init'") and str(copy) in problem


def test_a_manifest_row_with_a_renamed_adapter_method_is_reported() -> None:
    old = f"source: {_ADAPTER}.PtacController.restore_fmu_state"
    new = f"source: {_ADAPTER}.PtacController.set_fmu_state"
    rows = [r._replace(python=new) if r.python == old else r for r in MIRROR]
    (problem,) = check(C_DIR, rows)
    assert problem.startswith(f"row ptac_ctrl_fmu.c:ptac_model_check_state: the Python twin {new!r} does not resolve:")
    assert problem.endswith("defines no 'set_fmu_state'")


def test_a_renamed_python_twin_is_reported_as_its_row(monkeypatch: pytest.MonkeyPatch) -> None:
    """The twin renamed on the Python side: a patched module lacks implicit._damping."""
    import ptac_cosim.core.implicit as implicit

    monkeypatch.delattr(implicit, "_damping")
    comment, row = check(C_DIR)  # the comment above the C function that cites it, and the row
    assert row == (
        "row ptac_ctrl.c:damping: the Python twin 'ptac_cosim.core.implicit._damping' does not resolve: "
        "ptac_cosim.core.implicit has no attribute '_damping'"
    )
    assert comment.startswith("ptac_ctrl.c:") and "cites implicit._damping" in comment


def test_a_manifest_with_a_renamed_qualname_or_test_is_reported() -> None:
    rows = [r._replace(python="ptac_cosim.core.clock.tau_stepp") if r.c == "tau_schedule_limit" else r for r in MIRROR]
    no_test = "tests/test_native_ctrl.py::test_no_such_test"
    rows = [r._replace(test=no_test) if r.c == "ptac_ctrl_size" else r for r in rows]
    assert check(C_DIR, rows) == [
        "row ptac_ctrl.c:tau_schedule_limit: the Python twin 'ptac_cosim.core.clock.tau_stepp' does not resolve: "
        "ptac_cosim.core.clock has no attribute 'tau_stepp'",
        "row ptac_ctrl.c:ptac_ctrl_size: the test 'tests/test_native_ctrl.py::test_no_such_test' does not exist: "
        "tests/test_native_ctrl.py has no 'test_no_such_test'",
    ]


def test_a_stale_comment_citation_is_reported(c_copy: Path) -> None:
    """A comment citing a name where it no longer lives (sampled._damping moved to implicit)."""
    path = c_copy / "ptac_ctrl.c"
    text = path.read_text()
    assert "/* implicit._damping:" in text
    path.write_text(text.replace("/* implicit._damping:", "/* sampled._damping:"))
    (problem,) = check(c_copy)
    assert problem.startswith("ptac_ctrl.c:") and "cites sampled._damping" in problem


def test_twin_kinds() -> None:
    assert resolve_twin("ptac_cosim.core.clock.tau_step") is None
    assert resolve_twin("scipy.integrate._ode.dop853.run") is None
    assert resolve_twin("source: ptac_cosim.fmus._plants.ptac_plant.PtacPlant.step") is None
    assert "defines no" in resolve_twin("source: ptac_cosim.fmus._plants.ptac_plant.PtacPlant.stepp")
    assert resolve_twin(f"source: {_ADAPTER}.PtacController.on_exit_init") is None
    assert resolve_twin("source: ptac_cosim.fmus._fmu_src.ptac_fmu_base.SafeSlave.do_step") is None
    # a method where its class defines it: do_step is SafeSlave's, not PtacController's own
    assert "defines no 'do_step'" in resolve_twin(f"source: {_ADAPTER}.PtacController.do_step")
    assert resolve_twin("c-only: a buffer copy") is None
    assert resolve_twin("c-only:") == "c-only: without a description"
    assert resolve_twin("ptac_cosim.no_such_module.f") == "ptac_cosim has no attribute 'no_such_module'"


def test_the_manifest_module_documents_its_kinds() -> None:
    assert isinstance(manifest, types.ModuleType)
    kinds = {r.python.split(":")[0] for r in MIRROR if ":" in r.python}
    assert kinds <= {"python-semantics", "c-only", "source"}
    assert all(isinstance(r, Twin) and r.test.startswith("tests/") for r in MIRROR)


def test_the_shared_header_copy_is_what_python_prints() -> None:
    copy = (C_DIR / cshared.SHARED_H).read_text()
    assert copy == cshared.shared_h(), "run: python -m ptac_cosim.fmus.native.cshared"


def test_the_shared_header_follows_the_python_constants(monkeypatch: pytest.MonkeyPatch) -> None:
    from ptac_cosim.core import gains, sampling, stepping

    monkeypatch.setattr(stepping, "TAU_CAP", 7.5)
    monkeypatch.setattr(sampling, "SUBSTEPS_MAX", 123)
    monkeypatch.setattr(gains, "MODES", ("prescribed", "exponential"))
    text = cshared.shared_h()
    assert "#define PTAC_TAU_CAP 7.5 " in text
    assert "#define PTAC_SUBSTEPS_MAX 123 " in text
    assert '#define PTAC_MODES_TEXT "prescribed, exponential" ' in text
    assert "#define PTAC_N_MODES 2 " in text


def test_no_hand_kept_constant_is_left_in_the_c_sources() -> None:
    """The values the header carries are defined nowhere else in the C sources."""
    names = [line.split()[1] for line in cshared.shared_h().splitlines() if line.startswith("#define ")]
    for path in sorted(C_DIR.glob("*.[ch]")):
        if path.name == cshared.SHARED_H:
            continue
        text = path.read_text()
        for name in names:
            assert f"#define {name} " not in text, f"{path.name} defines {name} by hand"


def test_a_renamed_reference_function_is_reported(c_copy: Path) -> None:
    """The reference's compiled right-hand side is in the mirror too: a rename there is its row."""
    _planted(c_copy, "ptac_ref.c", "ptac_ref_switches", "ptac_ref_events")
    assert check(c_copy) == [
        "row ptac_ref.c:ptac_ref_switches: ptac_ref_switches is not defined in ptac_ref.c (renamed or removed?)",
        "ptac_ref.c:ptac_ref_events: a C function with no row in the manifest",
    ]
