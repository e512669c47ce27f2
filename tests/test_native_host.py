"""The native FMUs outside Python: a plain C host runs them (issue 16).

``tests/c/ptac_host.c`` is compiled here with ``cc`` (warning-free under ``-Wall -Wextra
-pedantic``, checked with -Werror), the native wing-rock controller and plant FMUs are built
and unzipped, and the host ``dlopen``s their ``binaries/linux64`` libraries and drives them
through fmi2 calls alone: the Gauss–Seidel closed loop on a τ-uniform grid (counter-based,
landing exactly on T(1 − 1e-6) and T(1 − 1e-9)), and random FMI call sequences (the host's
own fuzzer). Python only writes the host's config from the model descriptions and reads its
printed figures. The per-step wall time of the loop is printed (``pytest -s``), not asserted.

The win64 part (the host cross-built with ``python -m ziglang cc -target x86_64-windows-gnu``,
run under wine64 against the FMUs' ``binaries/win64`` DLLs) runs where ziglang and wine64 are
installed and skips, saying why, elsewhere.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from native_host import build_native, compile_host, extract, host_config, loop_settings, number, run_host

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc) on this machine")

SCENARIO = "wing-rock"


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    """The host, compiled with -Werror (a warning fails the fixture)."""
    out = tmp_path_factory.mktemp("host")
    try:
        return compile_host(out / "ptac_host")
    except subprocess.CalledProcessError as exc:  # pragma: no cover - the messages are the point
        pytest.fail(f"the C host does not compile warning-free:\n{exc.stderr}")


@pytest.fixture(scope="module")
def wing_rock(tmp_path_factory) -> dict[str, Path]:
    """The native wing-rock controller and plant FMUs, built and unzipped: {role: directory}."""
    root = tmp_path_factory.mktemp("native")
    fmus = build_native(SCENARIO, root / "fmus")
    return {role: extract(path, root / "unzipped" / role) for role, path in fmus.items()}


def tau_grid(T: float, dtau: float, h_max: float, end: float) -> list[float]:
    """The host's grid, computed independently (ptac_cosim.cosim.schedules.TauUniform with the two marks)."""
    m6, m9 = T * (1 - 1e-6), T * (1 - 1e-9)
    grid, t, i = [0.0], 0.0, 0
    while T - t >= h_max / -math.expm1(-dtau):
        nxt = (i + 1) * h_max
        if nxt >= m6 - 1e-3 * h_max:
            break
        i, t = i + 1, nxt
        grid.append(t)
    for ts, mark in ((t, m6), (m6, m9)):
        span = math.log((T - ts) / (T - mark))
        J = max(1, math.ceil(span / dtau - 1e-12))
        grid += [T - (T - ts) * math.exp(-j * (span / J)) for j in range(1, J)] + [mark]
    if end > m9:
        grid.append(T)
        if end > T:
            m = max(1, math.ceil((end - T) / h_max - 1e-9))
            grid += [T + k * ((end - T) / m) for k in range(1, m)] + [end]
    return grid


def loop(host: Path, dirs: dict[str, Path], tmp_path: Path, **overrides) -> tuple[subprocess.CompletedProcess, dict]:
    settings = {**loop_settings(SCENARIO), **overrides.pop("settings", {})}
    config = tmp_path / "loop.cfg"
    config.write_text(host_config(dirs, settings, **overrides))
    return run_host(host, "loop", config)


def test_closed_loop_through_fmi2_calls_alone(host, wing_rock, tmp_path):
    """‖x(T(1 − 1e-6))‖ ≤ 1e-6·‖x(0)‖ in a process that has no Python, on the scenario's τ grid
    (its T, Δτ and h_max: 0.5, 0.2, 0.01) and on to its stop time 1 s (the non-stop phase, u = 0)."""
    settings = loop_settings(SCENARIO)
    x0 = {"x0[1]": 0.2, "x0[2]": 0.0}  # the scenario's, set through fmi2SetReal before initialization
    proc, out = loop(host, wing_rock, tmp_path, settings={"repeat": 20, "profile": 1}, starts={"plant": x0})
    print(proc.stdout)
    assert proc.returncode == 0, proc.stderr[-3000:]
    grid = tau_grid(settings["T"], settings["dtau"], settings["h_max"], settings["end"])
    T = settings["T"]
    assert int(out["steps"]) == len(grid) - 1 and int(out["steps_to_1e-6"]) == grid.index(T * (1 - 1e-6))
    assert number(out, "mark_1e-6") == T * (1 - 1e-6) and number(out, "mark_1e-9") == T * (1 - 1e-9)  # exactly
    assert int(out["steps_to_1e-6"]) > 50  # it stepped: ~50 τ steps after the h_max phase
    assert number(out, "norm_x0") == 0.2
    ratio = number(out, "ratio_at_1e-6")
    assert ratio <= 1e-6, f"‖x‖/‖x(0)‖ = {ratio:.3e} at T(1 - 1e-6)"
    assert number(out, "norm_at_1e-9") <= number(out, "norm_at_1e-6")
    assert math.isfinite(number(out, "norm_end")) and number(out, "norm_end") <= 1e-6 * 0.2
    assert 0 < number(out, "max_abs_u") < 1e6
    assert int(out["logged_errors"]) == 0 and int(out["failures"]) == 0
    print(
        f"C host, wing rock: {out['steps']} steps, {number(out, 'per_step_us'):.3f} µs per step "
        f"(controller + plant doStep and the exchange; best of {out['repeat']} runs); of which the "
        f"controller's calls {number(out, 'ctrl_us_per_step'):.3f} µs, the plant's "
        f"{number(out, 'plant_us_per_step'):.3f} µs (clock reads around each FMU's calls)"
    )


def test_the_ratio_check_can_fail(host, wing_rock, tmp_path):
    """The same loop with the controller's T = 1 (the grid's T stays 0.5): at 0.5 the state is
    still far from 0, and the host says so in its figures (no status is wrong)."""
    settings = {"end": 0.0}  # to T(1 - 1e-9) only: past it the controller's guard would rightly warn
    proc, out = loop(host, wing_rock, tmp_path, settings=settings, starts={"controller": {"T": 1.0}})
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert number(out, "ratio_at_1e-6") > 1e-3


def test_host_exits_non_zero_on_a_refused_call(host, wing_rock, tmp_path):
    """A NaN initial state is refused at exitInitializationMode (fmi2Error): the host stops
    with exit status 1 and names the call."""
    proc, out = loop(host, wing_rock, tmp_path, starts={"plant": {"x0[1]": math.nan}})
    assert proc.returncode == 1, proc.stdout
    assert "fmi2ExitInitializationMode" in proc.stderr and "Error" in proc.stderr


def test_host_refuses_a_wrong_guid(host, wing_rock, tmp_path):
    config = tmp_path / "bad.cfg"
    text = host_config(wing_rock, loop_settings(SCENARIO))
    from fmpy import read_model_description

    guid = read_model_description(str(wing_rock["plant"] / "modelDescription.xml")).guid
    config.write_text(text.replace(guid, "{00000000-0000-0000-0000-000000000000}"))
    proc, _ = run_host(host, "loop", config)
    assert proc.returncode != 0
    assert "fmi2Instantiate returned NULL" in proc.stderr


def test_host_resolves_every_fmi2_function(host, wing_rock, tmp_path):
    config = tmp_path / "exports.cfg"
    config.write_text(host_config(wing_rock))
    proc, _ = run_host(host, "exports", config)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("34 fmi2 functions, default, 2.0") == 2, proc.stdout


def test_random_fmi_call_sequences_from_c(host, wing_rock, tmp_path):
    """The host's fuzzer: 400 sequences (200 per FMU) of random fmi2 calls, none Fatal, none
    returning a non-status, every output read that says OK finite; the refusal paths reached."""
    config = tmp_path / "fuzz.cfg"
    config.write_text(host_config(wing_rock, {"sequences": 400, "seed": 1, "ops": 40}))
    proc, out = run_host(host, "fuzz", config)
    print("\n".join(line for line in proc.stdout.splitlines() if not line.startswith("calls_")))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert int(out["sequences"]) == 400 and int(out["calls"]) > 400 * 20
    assert int(out["fatal"]) == 0 and int(out["nonfinite_outputs"]) == 0 and int(out["not_a_status"]) == 0
    assert int(out["status_Error"]) > 0 and int(out["status_Discard"]) > 0 and int(out["status_OK"]) > 0
    ok, _, _, error, _ = (int(v) for v in out["calls_fmi2DeSerializeFMUstate"].split())
    assert ok > 0 and error > 0  # good states read back, garbled ones refused
    ok, *_ = (int(v) for v in out["calls_fmi2DoStep"].split())
    assert ok > 100


# ---------------------------------------------------------------------------- win64 under wine
def _wine() -> str | None:
    """wine's 64-bit loader (Debian's package wine64 puts it in /usr/lib/wine, not on PATH)."""
    found = shutil.which("wine64") or shutil.which("wine")
    if found is None and Path("/usr/lib/wine/wine64").is_file():
        found = "/usr/lib/wine/wine64"
    return found


def _ziglang() -> bool:
    try:
        import ziglang  # noqa: F401
    except ImportError:
        return False
    return True


def windows_path(path: Path) -> str:
    """The path of a file of this machine as wine sees it (drive Z: is /)."""
    return "Z:" + str(Path(path).resolve()).replace("/", "\\")


@pytest.mark.skipif(not _ziglang(), reason="ziglang is not installed (pip install '.[native]')")
def test_host_cross_compiles_for_win64(tmp_path):
    exe = compile_host(tmp_path / "ptac_host", compiler=zig_cc(), windows=True)
    assert exe.read_bytes()[:2] == b"MZ"


def zig_cc() -> tuple[str, ...]:
    return (sys.executable, "-m", "ziglang", "cc", "-target", "x86_64-windows-gnu")


@pytest.mark.skipif(not _ziglang(), reason="ziglang is not installed (pip install '.[native]')")
@pytest.mark.skipif(_wine() is None, reason="wine64 is not installed (a report item; CI machines have no wine)")
def test_win64_closed_loop_under_wine(wing_rock, tmp_path):
    """The host cross-built for win64 (LoadLibrary/GetProcAddress) runs the closed loop against
    the FMUs' win64 DLLs under wine64."""
    for role, folder in wing_rock.items():
        if not list((folder / "binaries" / "win64").glob("*.dll")):
            pytest.skip(f"the {role} FMU carries no win64 DLL (built without ziglang?)")
    exe = compile_host(tmp_path / "ptac_host", compiler=zig_cc(), windows=True)
    config = tmp_path / "wine.cfg"
    config.write_text(host_config(wing_rock, {**loop_settings(SCENARIO), "repeat": 3}, path_style=windows_path))
    env = {"WINEDEBUG": "-all"}
    proc, out = run_host([_wine(), str(exe)], "loop", config, env=env, config_arg=windows_path(config), timeout=900)
    print(proc.stdout)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert number(out, "ratio_at_1e-6") <= 1e-6 and int(out["logged_errors"]) == 0
    print(f"win64 host under wine: {out['steps']} steps, {number(out, 'per_step_us'):.3f} µs per step")
