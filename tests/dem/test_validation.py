"""The item-7 validation cases against their analytic references (same code as the CLI)."""

import pytest

from jaxregolith.dem import validate as v


@pytest.mark.parametrize("e", [0.3, 0.5, 0.84])
def test_two_sphere_restitution(e):
    case = v.restitution(e)
    assert case.rel_error <= 0.01, case


def test_hertz_contact_time_as_e_to_1():
    case = v.hertz_contact_time_case()
    assert case.rel_error <= 0.02, case
    assert case.details["resolution"] < 0.02 / 4  # the step resolves the contact time


def test_jkr_pull_off_force():
    case = v.jkr_pull_off()
    assert case.rel_error <= 0.02, case
    # the contact breaks at EDEM's delta_c
    assert case.details["break_overlap_m"] == pytest.approx(case.details["delta_c_m"], rel=2e-3)


def test_energy_drift_without_damping_and_friction():
    case = v.energy_drift()
    assert case.details["n_contacts_total"] > 1000  # collisions did happen
    assert case.measured < 1e-3, case


def test_settled_bed_floor_force_equals_weight():
    case = v.floor_force()
    assert case.rel_error <= 0.005, case


def test_sphere_on_plane_sticks_below_coulomb_limit():
    case = v.incline(0.8)
    assert case.measured < 1e-3, case


def test_sphere_on_plane_slides_above_coulomb_limit():
    case = v.incline(1.2)
    assert case.rel_error <= 0.01, case
