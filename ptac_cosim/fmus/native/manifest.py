"""The C ↔ Python mirror of the native FMUs: one row per C function of the numerics and the FMU glue.

Each row of :data:`MIRROR` names a function defined in one of :data:`MIRRORED_FILES` (the
controller, the plants, their DOP853 stepper and the helpers of ``ptac_util.c``; and the FMU
glue of the controller, the plants and the plants from equations, ``ptac_ctrl_fmu.c``,
``ptac_plant_fmu.c``, ``ptac_eqplant_fmu.c``; and the monolithic reference's compiled right-hand
side, ``ptac_ref.c``, whose twin is ``PythonRHS``), its twin on the Python side and the test that
pins the two together. A row is keyed by its file and function: the three glue files define
the same ``ptac_model_*`` functions (``ptac_model.h``), each with its own row. The glue's twins
are the pythonfmu adapters' hooks and accessors (``fmu_src/ptac_controller.py``,
``fmu_src/ptac_fmu_base.py``, ``plants/ptac_plant.py``), not their FMI entry points:
``ptac_layer.c`` makes the checks ``SafeSlave``'s entry points make (the lifecycle, a refused
instance, a non-finite step) and then calls ``ptac_model_exit_init``, ``ptac_model_step``,
``ptac_model_check_state`` where ``exit_initialization_mode``, ``do_step`` and ``_set_fmu_state``
call ``on_exit_init``, ``step`` and ``restore_fmu_state``. :func:`.mirror.check_mirror` checks
the table against the C sources, the package and the tests (``tests/test_c_mirror.py``).

The twin is one of

* a qualified name that imports (``ptac_cosim.core.implicit.step_aware_u``; a method as
  ``module.Class.method``; a closure of a function by that function);
* ``source: <qualname>`` — a function, or a method as ``module.Class.method``, of a module that
  cannot be imported outside its FMU (the pythonfmu scripts read their resources at import),
  found by reading the module's source (a method where its class defines it, not inherited);
* ``python-semantics: <what>`` — a C helper that gives a Python operation's float semantics
  (where CPython raises, what ``min`` does with a NaN …), with no function of ours behind it;
* ``c-only: <why>`` — plumbing with no Python counterpart (a buffer copy, an entry point of
  the C API, the floating-point flags around the generated law unit).

The test is ``tests/<file>.py::<test function>`` (or ``::<Class>::<method>``): a one-by-one test
of the function against its twin (``tests/test_c_statics.py``, ``tests/test_c_statics_ctrl.py``,
``tests/test_c_statics_plant.py``, through builds with ``-DPTAC_EXPOSE_STATIC``) or the entry-point
parity test that covers it; for the glue, the native-vs-pythonfmu FMU test that drives the pair
(``tests/test_native_fmu.py``, ``tests/test_native_parity.py``, ``tests/test_fmi3.py``,
``tests/test_equations_plant.py``).
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["MIRROR", "MIRRORED_FILES", "Twin"]

#: The C files whose every function definition must have a row.
MIRRORED_FILES = (
    "ptac_ctrl.c", "ptac_plant.c", "ptac_eqplant.c", "ptac_dop853.c", "ptac_util.c",
    "ptac_ctrl_fmu.c", "ptac_plant_fmu.c", "ptac_eqplant_fmu.c", "ptac_ref.c",
)  # fmt: skip


class Twin(NamedTuple):
    """One row of the mirror: ``c`` in ``file`` ↔ ``python`` ↔ ``test``."""

    file: str
    c: str
    python: str
    test: str


_C = "ptac_cosim.core."
_SC = _C + "sampled.SampledController."
_IM = _C + "implicit."
_ST = _C + "stepping."
_GF = _C + "gains.GainFunction."
_PM = _C + "plants.PlantModel."
_EQ = _C + "equations."
_FMU_PLANT = "source: ptac_cosim.fmus._plants.ptac_plant.PtacPlant."
_FMU_CTRL = "source: ptac_cosim.fmus._fmu_src.ptac_controller.PtacController."
_FMU_BASE = "source: ptac_cosim.fmus._fmu_src.ptac_fmu_base.SafeSlave."

_PARITY = "tests/test_native_ctrl.py::test_parity"
_STATICS = "tests/test_c_statics.py::"
_SCC = "tests/test_c_statics_ctrl.py::"
_SCP = "tests/test_c_statics_plant.py::"
_PLANT = "tests/test_native_plant.py::"
_EQ_FMU = "tests/test_equations_plant.py::test_the_equation_forms_fmus_give_the_shipped_plants_trajectories"
_FMU = "tests/test_native_fmu.py::"
_NC = "tests/test_native_ctrl.py::"
_FMI3 = "tests/test_fmi3.py::"
_NATIVE_PARITY = "tests/test_native_parity.py::test_native_fmus_give_the_pythonfmu_trajectory"


def _rows(file: str, *rows: tuple[str, str, str]) -> tuple[Twin, ...]:
    return tuple(Twin(file, c, python, test) for c, python, test in rows)


_CTRL = _rows(
    "ptac_ctrl.c",
    # Python float semantics
    (
        "py_min",
        "python-semantics: builtins.min of two floats (a NaN first argument kept)",
        _STATICS + "test_py_float_semantics",
    ),
    (
        "py_max",
        "python-semantics: builtins.max of two floats (a NaN first argument kept)",
        _STATICS + "test_py_float_semantics",
    ),
    ("py_div", "python-semantics: float.__truediv__ (ZeroDivisionError on 0)", _STATICS + "test_py_float_semantics"),
    (
        "py_powi",
        "python-semantics: float.__pow__ with an integer exponent (OverflowError)",
        _STATICS + "test_py_float_semantics",
    ),
    (
        "py_math",
        "python-semantics: CPython math_1 (OverflowError / ValueError of a math function)",
        _STATICS + "test_py_float_semantics",
    ),
    ("py_exp", "python-semantics: math.exp", _STATICS + "test_py_float_semantics"),
    ("py_log1p", "python-semantics: math.log1p", _STATICS + "test_py_float_semantics"),
    ("py_expm1", "python-semantics: math.expm1", _STATICS + "test_py_float_semantics"),
    ("py_sqrt", "python-semantics: math.sqrt", _STATICS + "test_py_float_semantics"),
    (
        "law_flags_begin",
        "c-only: saves the caller's FE flags around the generated law unit (ptac_law_api.h)",
        _FMU + "test_host_fe_flags_are_left_as_they_were",
    ),
    (
        "law_flags_end",
        "c-only: FE flags raised by the law unit = where the Python point function raises",
        _FMU + "test_host_fe_flags_are_left_as_they_were",
    ),
    (
        "all_finite",
        "python-semantics: all(math.isfinite(v) for v in values)",
        _NC + "test_nonfinite_estimates_are_refused",
    ),
    ("copy", "c-only: a buffer copy (list(...) in Python)", _PARITY),
    ("py_exc_text", "source: ptac_cosim.fmus._fmu_src.ptac_fmu_base._describe", _NC + "test_extreme_points"),
    # gains.GainFunction
    ("is_prescribed", _GF + "horizon", _PARITY),
    ("horizon", _GF + "horizon", _SCC + "test_mu_point_eps_point_horizon"),
    ("law_raises", _C + "law.AdaptiveLaw.evaluate_point", _NC + "test_extreme_points"),
    ("mu_point", _GF + "mu_point", _SCC + "test_mu_point_eps_point_horizon"),
    ("eps_point", _GF + "eps_point", _SCC + "test_mu_point_eps_point_horizon"),
    # normal_form: the filter coefficients' polynomials in mu^(j)
    (
        "poly_find",
        "python-semantics: m in p of a Poly (an insertion-ordered dict): the out.get(m) of normal_form._add/_ddt",
        _SCC + "test_poly_operations",
    ),
    (
        "poly_accumulate",
        "python-semantics: out[m] = out.get(m, 0.0) + c (a new key last), the loop body of normal_form._add/_ddt",
        _SCC + "test_poly_operations",
    ),
    (
        "poly_drop_zeros",
        "python-semantics: {m: c for m, c in p.items() if c != 0.0}, the return of normal_form._add/_ddt",
        _SCC + "test_poly_operations",
    ),
    ("poly_add", _C + "normal_form._add", _SCC + "test_poly_operations"),
    ("poly_scale_mu", _C + "normal_form._scale_mu", _SCC + "test_poly_operations"),
    ("poly_ddt", _C + "normal_form._ddt", _SCC + "test_poly_operations"),
    ("filter_build", _C + "normal_form.FilterCoefficients.__init__", _SCC + "test_filter_build_and_poly_eval"),
    ("poly_eval", _C + "normal_form.FilterCoefficients._eval_point", _SCC + "test_filter_build_and_poly_eval"),
    # the point laws
    ("regressors", _C + "strict_feedback.StrictFeedbackLaw._evaluate_point", _PARITY),
    ("form_point", _C + "law.AdaptiveLaw._evaluate_point", _PARITY),
    ("law_point", _C + "law.AdaptiveLaw.evaluate_point", _PARITY),
    ("drift_point", _C + "law.AdaptiveLaw.drift_point", _PARITY),
    # stepping
    ("rk4", _ST + "_rk4", _SCC + "test_rk4_and_substep_count"),
    # estimator_step's closures: x_at (est_x_at), the t grid's lambda (est_rhs_t), f (est_rhs_tau)
    ("est_x_at", _ST + "estimator_step", _SCC + "test_estimator_step"),
    ("est_rhs_t", _ST + "estimator_step", _SCC + "test_estimator_step"),
    ("est_rhs_tau", _ST + "estimator_step", _SCC + "test_estimator_step"),
    (
        "substep_count",
        "python-semantics: max(substeps, math.ceil(v)) (OverflowError at inf), the sub-step count of"
        " stepping._tau_span and of estimator_step/estimator_increment outside the prescribed-time mode",
        _SCC + "test_rk4_and_substep_count",
    ),
    ("estimator_step", _ST + "estimator_step", _SCC + "test_estimator_step"),
    ("estimator_increment", _ST + "estimator_increment", _SCC + "test_estimator_increment"),
    ("recommended_step", _ST + "recommended_step", _SCC + "test_recommended_step"),
    ("fixed_step_guard_trips", _ST + "fixed_step_guard_trips", _STATICS + "test_fixed_step_guard_trips"),
    # sampled.SampledController and implicit
    ("push_warning", _C + "errors.ConditionWarning", _NC + "test_condition_warnings"),
    ("law_on", _SC + "law_on", _PARITY),
    ("project", _SC + "_project", _SCC + "test_project_and_x_at"),
    ("x_at", _SC + "_x_at", _SCC + "test_project_and_x_at"),
    ("current_estimates", _SC + "_current_estimates", _PARITY),
    ("predicted_step", _SC + "predicted_step", _SCC + "test_predicted_step"),
    ("chain_rhs", _IM + "chain_state", _PARITY),
    ("chain_state", _IM + "chain_state", _PARITY),
    ("chain_end", _IM + "chain_end", _PARITY),
    ("damping", _IM + "_damping", _STATICS + "test_damping_and_implicit_control"),
    ("implicit_control", _IM + "implicit_control", _STATICS + "test_damping_and_implicit_control"),
    ("gain_measurement", _SC + "_gain_measurement", _SCC + "test_gain_interval_and_measurement"),
    ("gain_interval", _SC + "gain_interval", _SCC + "test_gain_interval_and_measurement"),
    ("step_aware_u", _IM + "step_aware_u", _PARITY),
    ("contraction_end", _IM + "contraction", _PARITY),
    ("contraction", _IM + "contraction", _PARITY),
    ("hint_candidate", _IM + "contraction_hint", _PARITY),
    ("contraction_hint", _IM + "contraction_hint", _PARITY),
    ("implicit_u", _SC + "_implicit_u", _PARITY),
    ("diag_name", _C + "law.AdaptiveLaw.diagnostic_names", _NC + "test_nonfinite_estimates_are_refused"),
    ("estimate_name", _C + "law.estimate_names", _NC + "test_nonfinite_estimates_are_refused"),
    ("refused", _SC + "_refused", _NC + "test_nonfinite_estimates_are_refused"),
    ("law_error", _SC + "_law_error", _NC + "test_nonfinite_estimates_are_refused"),
    ("compute", _SC + "_compute", _PARITY),
    ("tau_schedule_limit", _C + "sampled._tau_schedule_limit", _STATICS + "test_tau_schedule_limit"),
    ("ptac_ctrl_x_error", _SC + "x_error", _NC + "test_step_refusals"),
    ("x_ok", _SC + "x_error", _NC + "test_step_refusals"),
    ("check_guard", _SC + "_check_guard", _PARITY),
    ("output", _SC + "output", _PARITY),
    ("exc_msg", "source: ptac_cosim.fmus._fmu_src.ptac_fmu_base._describe", _NC + "test_extreme_points"),
    ("ptac_ctrl_output", _SC + "output", _PARITY),
    ("ptac_ctrl_output_exc", _SC + "output", _NC + "test_extreme_points"),
    ("oracle_output", _SC + "oracle_output", _PARITY),
    ("ptac_ctrl_oracle_output", _SC + "oracle_output", _PARITY),
    ("ptac_ctrl_oracle_output_exc", _SC + "oracle_output", _PARITY),
    ("estimates", _SC + "estimates", _PARITY),
    ("ptac_ctrl_estimates", _SC + "estimates", _PARITY),
    ("ptac_ctrl_estimates_exc", _SC + "estimates", _NC + "test_extreme_points"),
    ("ptac_ctrl_set_input", _SC + "set_input", _PARITY),
    ("ptac_ctrl_get_input", "c-only: reads back an input (the FMI layer's fmi2GetReal of an input)", _PARITY),
    ("ptac_ctrl_time", "c-only: the controller's time (SampledController.time, an attribute)", _PARITY),
    ("step_exc", _SC + "step", _NC + "test_step_work_is_bounded"),
    ("ptac_ctrl_step", _SC + "step", _PARITY),
    ("ptac_ctrl_pop_warning", _C + "errors.ConditionWarning", _NC + "test_condition_warnings"),
    ("ptac_ctrl_size", "c-only: sizeof(PtacCtrl) for the FMI layer's and the tests' buffers", _PARITY),
    # parameter checks
    ("repr_seq", "python-semantics: repr of a tuple/list of floats", _NC + "test_parameter_errors_wing_rock"),
    ("perr", _C + "errors.ParameterError", _NC + "test_parameter_errors_wing_rock"),
    ("check_finite", _C + "gains.check_finite", _NC + "test_parameter_errors_wing_rock"),
    ("check_sampling", _C + "sampling.SamplingParams.__post_init__", _NC + "test_parameter_errors_wing_rock"),
    ("check_gain", _GF + "__post_init__", _NC + "test_parameter_errors_wing_rock"),
    ("check_params", _C + "params.ControllerParams.__post_init__", _NC + "test_parameter_errors_other_laws"),
    ("check_theorem", _C + "params.ControllerParams.check_theorem", _NC + "test_condition_warnings"),
    ("setup", _SC + "__init__", _PARITY),
    ("ptac_ctrl_init", _SC + "__init__", _PARITY),
    ("ptac_ctrl_check_state", _SC + "set_state", _NC + "test_check_state_refuses_what_set_state_refuses"),
)

_PLANT_ROWS = _rows(
    "ptac_plant.c",
    ("ptac_plant_n", _PM + "state_names", _PLANT + "test_data_names_and_defaults"),
    (
        "ptac_plant_ndata",
        "python-semantics: len(dataclasses.fields(cls)) of a PlantModel",
        _PLANT + "test_data_names_and_defaults",
    ),
    (
        "ptac_plant_data_name",
        "python-semantics: dataclasses.fields(cls)[i].name of a PlantModel",
        _PLANT + "test_data_names_and_defaults",
    ),
    ("ptac_plant_defaults", _C + "plants.get_plant", _PLANT + "test_data_names_and_defaults"),
    ("ptac_plant_check", _PM + "__post_init__", _PLANT + "test_check_messages_are_parameter_errors"),
    ("ptac_plant_switch_omega", _PM + "switch_omega", _PLANT + "test_switching_times_and_branch"),
    ("py_sin", "python-semantics: math.sin (ValueError: math domain error)", _SCP + "test_py_sin_cos"),
    ("py_cos", "python-semantics: math.cos (ValueError: math domain error)", _SCP + "test_py_sin_cos"),
    # dynamics: WingRock.dynamics_point and Benchmark.dynamics_point (the test compares both)
    ("dynamics", _C + "plants.WingRock.dynamics_point", _SCP + "test_dynamics"),
    ("ptac_plant_dynamics", _PM + "dynamics_point", _PLANT + "test_dynamics_bit_identical"),
    (
        "rhs_eval",
        "source: ptac_cosim.fmus._plants.ptac_plant._Guarded.dynamics_point",
        _PLANT + "test_budget_boundary_matches_guarded",
    ),
    ("rhs_cb", "c-only: the DOP853 callback over rhs_eval", _PLANT + "test_plant_step_matches_python"),
    ("dop853", "scipy.integrate._ode.dop853", _PLANT + "test_plant_step_matches_python"),
    # switch_range: the range m0..m1 and the period of _switches' candidates
    ("switch_range", _C + "plants._switches", _SCP + "test_switch_range"),
    ("ptac_plant_switching_times", _PM + "switching_times", _PLANT + "test_switching_times_and_branch"),
    ("ptac_plant_branch", _PM + "branch", _PLANT + "test_switching_times_and_branch"),
    ("plant_piece", _ST + "plant_step", _PLANT + "test_plant_step_matches_python"),
    ("plant_step", _ST + "plant_step", _PLANT + "test_plant_step_matches_python"),
    ("ptac_plant_step_ex", _FMU_PLANT + "step", _PLANT + "test_refusal_texts"),
    ("ptac_plant_step", _FMU_PLANT + "step", _PLANT + "test_plant_step_matches_python"),
)

_EQPLANT_ROWS = _rows(
    "ptac_eqplant.c",
    ("eq_rhs", _EQ + "EquationPlant.dynamics_point", _EQ_FMU),
    ("sgn", "python-semantics: float(numpy.sign(v)) of a float", _EQ_FMU),
    ("initial_signs", _EQ + "initial_signs", _EQ_FMU),
    ("integrate", _EQ + "_integrate", _EQ_FMU),
    ("crossed", _EQ + "_crossed", _EQ_FMU),
    ("watch", _EQ + "_integrate", _EQ_FMU),
    ("locate", _EQ + "_locate", _EQ_FMU),
    ("ptac_eqplant_check", _EQ + "EquationPlant.__init__", _EQ_FMU),
    ("ptac_eqplant_step", _EQ + "step_with_events", _EQ_FMU),
)

_DOP853_ROWS = _rows(
    "ptac_dop853.c",
    ("dop_hinit", "scipy.integrate._ode.dop853", _PLANT + "test_plant_step_matches_python"),
    ("ptac_dop853", "scipy.integrate._ode.dop853.run", _PLANT + "test_plant_step_matches_python"),
    ("ptac_dop853_h0", "scipy.integrate._ode.dop853.run", _EQ_FMU),
)

_UTIL_ROWS = _rows(
    "ptac_util.c",
    (
        "ptac_repr",
        "python-semantics: builtins.repr of a float (the shortest round trip)",
        _STATICS + "test_repr_and_format",
    ),
    ("ptac_fmt_g", "python-semantics: format(v, '.<prec>g')", _STATICS + "test_repr_and_format"),
    ("ptac_msg", "c-only: snprintf into a bounded buffer, always terminated", _NC + "test_parameter_errors_wing_rock"),
)

# The FMU glue (ptac_model.h over the numerics): ptac_layer.c holds what SafeSlave's FMI entry points
# check (the lifecycle, a refused instance, a non-finite t or h) and calls these where the adapter
# calls its hooks (on_exit_init, step, restore_fmu_state) and its variables' getters and setters.
_MODEL_BLOCK = "c-only: the model block's size (the layer's allocation, the FMU state's size check)"
_PARAM_BLOCK = "c-only: the parameter block the layer's generated setters and getters address (the adapter's dict)"
_NO_EARLY_RETURN = "c-only: FMI 3.0 early return (pythonfmu FMUs are FMI 2.0): a plant takes any step"

_CTRL_FMU_ROWS = _rows(
    "ptac_ctrl_fmu.c",
    (
        "ctrl_of",
        "c-only: the controller inside the model block (PtacController._ctrl, an attribute)",
        _FMU + "test_instances_are_independent",
    ),
    (
        "cctrl_of",
        "c-only: ctrl_of for a read-only model block (PtacController._ctrl, an attribute)",
        _FMU + "test_state_round_trip_is_bit_identical",
    ),
    ("ptac_model_size", _MODEL_BLOCK, _FMU + "test_garbled_or_foreign_state_is_refused"),
    ("ptac_model_params", _PARAM_BLOCK, _FMU + "test_fixed_parameter_after_initialization"),
    # __init__: the inputs 0 and no controller before exitInitializationMode
    ("ptac_model_reset", _FMU_CTRL + "__init__", _FMU + "test_invalid_parameter_is_an_error_and_refuses_every_step"),
    ("flush_warnings", _FMU_CTRL + "_flush_warnings", _FMU + "test_same_log_and_outputs_as_the_pythonfmu_fmus"),
    (
        "ptac_model_exit_init",
        _FMU_CTRL + "on_exit_init",
        _FMU + "test_invalid_parameter_is_an_error_and_refuses_every_step",
    ),
    # the input variables' getter: a closure of __init__ (self._ctrl.x[i], or self._x[i] before initialization)
    ("ptac_model_get_input", _FMU_CTRL + "__init__", _FMU + "test_controller_inputs_read_back_as_set"),
    ("ptac_model_set_input", _FMU_CTRL + "_set_input", _FMU + "test_non_finite_controller_input"),
    # _output's first branch (no controller: before initialization, or refused)
    ("start_output", _FMU_CTRL + "_output", _FMU + "test_invalid_parameter_is_an_error_and_refuses_every_step"),
    # _get's ArithmeticError branch: "getReal(name) = OverflowError: ...: non-finite value refused (reads 0.0)"
    ("arithmetic_error", _FMU_BASE + "_get", _FMU + "test_same_log_and_outputs_as_the_pythonfmu_fmus"),
    ("ptac_model_get_output", _FMU_CTRL + "_output", _FMU + "test_same_log_and_outputs_as_the_pythonfmu_fmus"),
    ("ptac_model_step", _FMU_CTRL + "step", _NATIVE_PARITY),
    ("ptac_model_check_state", _FMU_CTRL + "restore_fmu_state", _FMU + "test_state_round_trip_is_bit_identical"),
    (
        "ptac_model_step_end",
        "c-only: FMI 3.0 early return at t + h_next, landing on T(1 - delta) (pythonfmu FMUs are FMI 2.0)",
        _FMI3 + "test_early_return_point_and_consistency",
    ),
)

_PLANT_FMU_ROWS = _rows(
    "ptac_plant_fmu.c",
    ("ptac_model_size", _MODEL_BLOCK, _FMU + "test_garbled_or_foreign_state_is_refused"),
    ("ptac_model_params", _PARAM_BLOCK, _FMU + "test_fixed_parameter_after_initialization"),
    ("ptac_model_reset", _FMU_PLANT + "__init__", _FMU + "test_plant_discards"),
    (
        "ptac_model_exit_init",
        _FMU_PLANT + "on_exit_init",
        _FMU + "test_plant_refuses_invalid_data_at_exit_initialization",
    ),
    # _variable: the getters of u and of x_i (x0[i] before initialization: _set_x0 sets both)
    ("ptac_model_get_input", _FMU_PLANT + "_variable", _FMU + "test_state_round_trip_is_bit_identical"),
    ("ptac_model_set_input", _FMU_PLANT + "_set_u", _FMU + "test_plant_discards"),
    ("ptac_model_get_output", _FMU_PLANT + "_variable", _FMU + "test_plant_discards"),
    ("ptac_model_step", _FMU_PLANT + "step", _FMU + "test_plant_discards"),
    ("ptac_model_check_state", _FMU_PLANT + "restore_fmu_state", _FMU + "test_state_round_trip_is_bit_identical"),
    (
        "ptac_model_step_end",
        _NO_EARLY_RETURN,
        _FMI3 + "test_fixed_step_importer_with_early_return_reaches_the_prescribed_time",
    ),
)

# A plant from equations: the same adapter (PtacPlant, its model an EquationPlant)
_EQPLANT_FMU_ROWS = _rows(
    "ptac_eqplant_fmu.c",
    ("ptac_model_size", _MODEL_BLOCK, _EQ_FMU),
    ("ptac_model_params", _PARAM_BLOCK, _EQ_FMU),
    ("ptac_model_reset", _FMU_PLANT + "__init__", _EQ_FMU),
    ("ptac_model_exit_init", _FMU_PLANT + "on_exit_init", _EQ_FMU),
    ("ptac_model_get_input", _FMU_PLANT + "_variable", _EQ_FMU),
    ("ptac_model_set_input", _FMU_PLANT + "_set_u", _EQ_FMU),
    ("ptac_model_get_output", _FMU_PLANT + "_variable", _EQ_FMU),
    ("ptac_model_step", _FMU_PLANT + "step", _EQ_FMU),
    ("ptac_model_check_state", _FMU_PLANT + "restore_fmu_state", _FMU + "test_equation_plant_state_round_trip"),
    ("ptac_model_step_end", _NO_EARLY_RETURN, _EQ_FMU),
)

# The monolithic reference's compiled right-hand side (engines/reference_rhs.py: CompiledRHS loads
# it; PythonRHS is the same closed loop in Python floats, the fallback without a C compiler).
_RHS = "ptac_cosim.engines.reference_rhs."
_REF = "tests/test_reference_fast.py::"
_SAME_RHS = _REF + "test_compiled_rhs_is_the_python_one"
_REF_ROWS = _rows(
    "ptac_ref.c",
    ("ptac_ref_layout", "c-only: the context block's layout, which CompiledRHS fills", _SAME_RHS),
    ("ptac_ref_spec_hash", "c-only: the law spec the library was built for, checked on load", _REF + "test_rhs_choice"),
    ("clock", _RHS + "PythonRHS._clock", _SAME_RHS),
    ("gains", _RHS + "prescribed_mu", _REF + "test_prescribed_mu_from_the_remaining_time"),
    ("law", _RHS + "PythonRHS._law", _SAME_RHS),
    ("plant", _C + "plants.PlantModel.dynamics_point", _SAME_RHS),
    ("ptac_ref_rhs", _RHS + "PythonRHS.__call__", _SAME_RHS),
    ("ptac_ref_switches", _RHS + "PythonRHS.switches", _SAME_RHS),
)

#: The rows, by file then in the order of the C source.
MIRROR: tuple[Twin, ...] = (
    (_CTRL + _PLANT_ROWS + _EQPLANT_ROWS + _DOP853_ROWS + _UTIL_ROWS)  # the numerics
    + (_CTRL_FMU_ROWS + _PLANT_FMU_ROWS + _EQPLANT_FMU_ROWS)  # the FMU glue
    + _REF_ROWS  # the reference's right-hand side
)
