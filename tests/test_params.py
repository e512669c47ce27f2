"""Controller parameters: hard rules and theorem conditions, each naming the culprit."""

import warnings

import numpy as np
import pytest

from ptac_cosim.core.errors import ConditionWarning, ParameterError
from ptac_cosim.core.params import ControllerParams

WING = dict(k=(3.0, 3.0), theta_hat0=(0.0, 0.0), Gamma=(1.0, 1.0), b_lower=1.8, T=0.5)


def test_valid_defaults_and_gamma_forms():
    p = ControllerParams(**WING)
    assert p.n == 2 and p.q == 2
    np.testing.assert_array_equal(p.gamma_matrix, np.eye(2))
    assert ControllerParams(**{**WING, "Gamma": 2.0}).gamma_matrix[1, 1] == 2.0
    full = ControllerParams(**{**WING, "Gamma": [[2.0, 0.5], [0.5, 1.0]]})
    assert full.gamma_matrix[0, 1] == 0.5
    np.testing.assert_array_equal(p.initial_estimates, [0, 0, 0, 1])
    p.check_theorem("normal", 2, 2)


@pytest.mark.parametrize(
    "change, culprit, rule",
    [
        ({"T": 0.0}, "T", "> 0"),
        ({"T": -2.0}, "T", "> 0"),
        ({"T": float("nan")}, "T", "finite"),
        ({"eps0": 0.0}, "eps0", "> 0"),
        ({"eps0": float("inf")}, "eps0", "finite"),
        ({"Gamma": [[1.0, 2.0], [2.0, 1.0]]}, "Gamma", "positive definite"),
        ({"Gamma": [[1.0, 0.3], [0.0, 1.0]]}, "Gamma", "symmetric"),
        ({"Gamma": [1.0, -1.0]}, "Gamma", "positive definite"),
        ({"Gamma": [1.0, 1.0, 1.0]}, "Gamma", "q = 2"),
        ({"Gamma": [[float("nan"), 0], [0, 1]]}, "Gamma", "finite"),
        ({"k": (3.0, float("nan"))}, "k[2]", "finite"),
        ({"k": ()}, "k", "non-empty"),
        ({"theta_hat0": (0.0, float("inf"))}, "theta_hat0[2]", "finite"),
        ({"gamma_delta": -0.1}, "gamma_delta", ">= 0"),
        ({"gamma_rho": -0.1}, "gamma_rho", ">= 0"),
        ({"delta_hat0": -1.0}, "delta_hat0", ">= 0"),
        ({"rho_hat0": 0.0}, "rho_hat0", "non-zero"),
        ({"b_lower": 0.0}, "b_lower", "> 0"),
        ({"b_sign": 2}, "b_sign", "+1 or -1"),
        ({"mode": "fast"}, "mode", "one of"),
    ],
)
def test_hard_rules(change, culprit, rule):
    with pytest.raises(ParameterError) as info:
        ControllerParams(**{**WING, **change})
    err = info.value
    assert err.name == culprit, str(err)
    assert rule in str(err)
    assert str(err).startswith(f"{culprit} = ")


def test_wrong_lengths_against_the_law():
    p = ControllerParams(**WING)
    with pytest.raises(ParameterError, match="k = .*n = 3"):
        p.check_theorem("normal", 3, 2)
    with pytest.raises(ParameterError, match="theta_hat0 = .*q = 1"):
        p.check_theorem("normal", 2, 1)


@pytest.mark.parametrize(
    "form, change, culprit, rule",
    [
        ("normal", {"k": (1.5, 3.0)}, "k[1]", "k_1 > 2 violated"),
        ("normal", {"k": (3.0, 0.5)}, "k[2]", "1/(b_lower*|rho_hat0|)"),
        ("normal", {"rho_hat0": -1.0}, "rho_hat0", "sgn(rho_hat0) = sgn(b)"),
        ("normal", {"gamma_rho": 0.0}, "gamma_rho", "gamma_rho > 0"),
        ("strict-feedback", {"k": (3.0, 0.9)}, "k[2]", "k_2 > 1 violated"),
    ],
)
def test_theorem_conditions_raise_or_warn(form, change, culprit, rule):
    p = ControllerParams(**{**WING, **change})
    with pytest.raises(ParameterError) as info:
        p.check_theorem(form, 2, 2)
    assert info.value.name == culprit and rule in str(info.value)
    relaxed = p.replace(check_conditions=False)
    with pytest.warns(ConditionWarning, match=culprit.replace("[", r"\[").replace("]", r"\]")):
        relaxed.check_theorem(form, 2, 2)


def test_normal_form_does_not_require_k_n_above_one():
    # Theorem 2 needs k > 1/(b_lower rho_hat0) only; strict feedback also needs k_n > 1.
    p = ControllerParams(**{**WING, "k": (3.0, 0.9)})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        p.check_theorem("normal", 2, 2)


@pytest.mark.parametrize("form", ["strict-feedback", "normal", "hua"])
def test_adaptive_forms_need_positive_gains_even_without_conditions(form):
    p = ControllerParams(**{**WING, "k": (3.0, -1.0), "check_conditions": False})
    with pytest.raises(ParameterError, match=r"k\[2\] = -1.0: must be > 0"):
        p.check_theorem(form, 2, 2)


def test_linear_form_takes_any_finite_gain_row_and_has_no_conditions():
    # u = -K x: an LQR row may have either sign; gamma_rho = 0 is no theorem condition here
    p = ControllerParams(**{**WING, "k": (-0.4, 2.5), "gamma_rho": 0.0})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        p.check_theorem("linear", 2, 2)


@pytest.mark.parametrize(
    "change, culprit, rule",
    [
        ({"k": (2.0, 3.0)}, "k[1]", "k_1 > 2 violated"),
        ({"k": (3.0, 2.0)}, "k[2]", "Hua et al. condition k_n > n = 2"),
        ({"rho_hat0": -0.5}, "rho_hat0", "sgn(rho_hat0) = sgn(b)"),
    ],
)
def test_hua_conditions(change, culprit, rule):
    p = ControllerParams(**{**WING, "gamma_rho": 0.0, **change})
    with pytest.raises(ParameterError) as info:
        p.check_theorem("hua", 2, 2)
    assert info.value.name == culprit and rule in str(info.value)


def test_hua_does_not_need_the_rho_conditions():
    # b is known (rho_hat0 = 1/b fixed): neither gamma_rho > 0 nor k_n > 1/(b_lower rho_hat0)
    p = ControllerParams(**{**WING, "k": (3.0, 2.5), "gamma_rho": 0.0, "rho_hat0": 0.1})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        p.check_theorem("hua", 2, 2)


def test_from_mapping_rejects_unknown_key():
    with pytest.raises(ParameterError, match="Tee = 1.*unknown controller parameter"):
        ControllerParams.from_mapping({**WING, "Tee": 1.0})


# ---------------------------------------------------------------------------------------------- from_fmu_values
def _fmu_values(p: ControllerParams) -> dict:
    """The controller FMU's parameter values (FMI names) for p, and the sampling defaults."""
    from ptac_cosim.core.sampling import SamplingParams
    from ptac_cosim.fmus.parameters import controller_start_values

    s = SamplingParams()
    return {**controller_start_values(p), **{name: getattr(s, name) for name in s.names()}}


@pytest.mark.parametrize(
    "changes",
    [
        {},
        {"mode": "exponential", "rate": 2.0},
        {"mode": "super-exponential", "rate": 0.3, "eps0": 1.0, "eps_decay": 0.1},
        {"mode": "asymptotic", "b_upper": 4.0, "b_sign": -1, "rho_hat0": -1.0},
        {"Gamma": (2.0, 0.5), "gamma_delta": 0.0, "check_conditions": False},
    ],
)
def test_from_fmu_values_round_trips_the_fmu_parameters(changes):
    """ControllerParams -> the FMU's parameter values (fmus.parameters) -> from_fmu_values is the identity,
    for the FMI names (k[i], Gamma[j], theta_hat0[j]) and for the vectors given whole."""
    from ptac_cosim.fmus.parameters import controller_defaults

    p = ControllerParams(**{**WING, **changes})
    values = _fmu_values(p)
    assert "k[1]" in values and "h_max" in values  # FMI names; the sampling parameters are ignored
    back = ControllerParams.from_fmu_values(values)
    assert back == p
    assert back.rate == p.rate and back.gain == p.gain
    assert ControllerParams.from_fmu_values(controller_defaults(p)) == p


def test_from_fmu_values_uses_the_rate_of_its_mode_only():
    values = {**_fmu_values(ControllerParams(**WING)), "rate_exponential": 3.0, "rate_super_exponential": 0.7}
    assert ControllerParams.from_fmu_values(values).rate == 0.0  # prescribed: the mode's default
    assert ControllerParams.from_fmu_values({**values, "mode": "exponential"}).rate == 3.0
    assert ControllerParams.from_fmu_values({**values, "mode": "super-exponential"}).rate == 0.7


@pytest.mark.parametrize(
    "fmi, change",
    [
        ({"b_lower": -1.0}, {"b_lower": -1.0}),
        ({"T": 0.0}, {"T": 0.0}),
        ({"Gamma[2]": -1.0}, {"Gamma": [1.0, -1.0]}),  # the adapter has always passed diag Γ as a list
        ({"k[2]": float("nan")}, {"k": (3.0, float("nan"))}),
        ({"mode": "bogus"}, {"mode": "bogus"}),
        ({"b_sign": 2}, {"b_sign": 2}),
        ({"b_upper": 1.0}, {"b_upper": 1.0}),
        ({"rho_hat0": 0.0}, {"rho_hat0": 0.0}),
    ],
)
def test_from_fmu_values_raises_the_constructors_error(fmi, change):
    """An invalid FMU value raises the ParameterError the constructor raises for it (same message)."""
    with pytest.raises(ParameterError) as direct:
        ControllerParams(**{**WING, **change})
    with pytest.raises(ParameterError) as mapped:
        ControllerParams.from_fmu_values({**_fmu_values(ControllerParams(**WING)), **fmi})
    assert str(mapped.value) == str(direct.value)
    assert mapped.value.name == direct.value.name


def test_sampling_params_from_fmu_values():
    from ptac_cosim.core.sampling import SamplingParams

    values = {**_fmu_values(ControllerParams(**WING)), "discretisation": "emulation", "h_max": 0.01, "substeps": 3}
    s = SamplingParams.from_fmu_values(values)
    assert s == SamplingParams(discretisation="emulation", h_max=0.01, substeps=3)
    with pytest.raises(ParameterError, match="h_max") as err:
        SamplingParams.from_fmu_values({**values, "h_max": -1.0})
    with pytest.raises(ParameterError) as direct:
        SamplingParams(discretisation="emulation", h_max=-1.0, substeps=3)
    assert str(err.value) == str(direct.value)
